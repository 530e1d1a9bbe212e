"""`bench/quadrature_rule.py`: the 8-point rule behind docs/fe-convergence.md's
"Twenty-seventh session" measurement, and its swap into scikit-fem."""

import itertools
import math

import numpy as np
import pytest

from fe_helpers import load_bench_script


@pytest.fixture(scope="module")
def qr():
    return load_bench_script("quadrature_rule")


def test_the_rule_is_positive_interior_and_exact_to_degree_three_but_not_four(qr):
    pts, w = qr.degree3_rule()
    assert pts.shape == (3, 8) and np.all(w > 0)
    assert np.all(pts > 0) and np.all(pts.sum(axis=0) < 1)  # inside skfem's reference tetrahedron
    worst = {3: 0.0, 4: 0.0}
    for e in itertools.product(range(5), repeat=3):
        if sum(e) <= 4:
            exact = math.prod(math.factorial(k) for k in e) / math.factorial(sum(e) + 3)
            error = abs(np.sum(w * np.prod(pts ** np.array(e)[:, None], axis=0)) - exact)
            for degree in worst:
                if sum(e) <= degree:
                    worst[degree] = max(worst[degree], error)
    assert worst[3] < 1e-15
    assert worst[4] > 1e-6  # degree 4 is out of reach of two such orbits


def test_the_swap_reaches_the_basis_and_is_undone(qr):
    import skfem as fem
    from skfem.quadrature import get_quadrature_tet

    mesh = fem.MeshTet().refined(1)
    rule = qr.degree3_rule()
    with qr.tet_rule(5, rule):
        inside = fem.CellBasis(mesh, fem.ElementTetP2(), intorder=5)
    after = fem.CellBasis(mesh, fem.ElementTetP2(), intorder=5)
    assert inside.X.shape[1] == 8 and after.X.shape[1] == get_quadrature_tet(5)[0].shape[1] == 14
    # both integrate a cubic exactly on the unit cube
    cubic = fem.Functional(lambda w: w.x[0] ** 3 + w.x[0] * w.x[1] * w.x[2])
    assert cubic.assemble(inside) == pytest.approx(0.25 + 0.125, rel=1e-13)
    assert cubic.assemble(after) == pytest.approx(0.375, rel=1e-13)
