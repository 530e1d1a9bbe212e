"""The symmetric-indefinite direct solver: PARDISO and the SuperLU fallback agree on
the bordered saddle-point matrix (zero diagonal blocks included)."""

import numpy as np
import pytest

from actuator_fe.assembly import MixedProblem
from actuator_fe.linsolve import SymmetricSolver, pardiso_available
from actuator_fe.materials import Gent, NeoHookean
from fe_helpers import coarse_actuator_at_random_state, cube_patch


def _system():
    tm = cube_patch(n=2)
    mats = {"ecoflex": Gent(shear_modulus_Pa=1.0, locking_parameter=5.0),
            "elite": NeoHookean(shear_modulus_Pa=20.0, bulk_modulus_Pa=1e5)}
    pb = MixedProblem(tm, mats)
    z = pb.zero_state()
    z[pb.free] = 0.01 * np.random.default_rng(0).standard_normal(pb.n_free)
    ev = pb.evaluate(z, -0.9)
    upper = ev.matrix
    dense = upper.toarray()
    return upper, dense + dense.T - np.diag(np.diag(dense)), ev.residual


@pytest.mark.parametrize("backend", ["superlu", pytest.param("pardiso", marks=pytest.mark.skipif(
    not pardiso_available(), reason="pypardiso/MKL not installed"))])
def test_solves_bordered_system(backend):
    upper, full, b = _system()
    solver = SymmetricSolver(backend)
    solver.factor(upper)
    x = solver.solve(b)
    assert np.linalg.norm(full @ x - b) < 1e-9 * np.linalg.norm(b)
    # factor reuse: a second right-hand side with the same factors
    x2 = solver.solve(2 * b)
    assert np.allclose(x2, 2 * x)
    # refactoring the same pattern (symbolic analysis reused)
    solver.factor(upper)
    assert np.allclose(solver.solve(b), x)
    if backend == "pardiso":
        pos, neg = solver.inertia()
        assert pos + neg == full.shape[0] and neg > 0  # indefinite


def test_unknown_backend():
    with pytest.raises(ValueError, match="backend"):
        SymmetricSolver("umfpack")


@pytest.mark.parametrize("backend", ["superlu", pytest.param("pardiso", marks=pytest.mark.skipif(
    not pardiso_available(), reason="pypardiso/MKL not installed"))])
def test_two_factor_sets_of_one_pattern(backend):
    tm = cube_patch(n=2)
    mats = {"ecoflex": Gent(shear_modulus_Pa=1.0, locking_parameter=5.0),
            "elite": NeoHookean(shear_modulus_Pa=20.0, bulk_modulus_Pa=1e5)}
    pb = MixedProblem(tm, mats)
    rng = np.random.default_rng(1)
    upper, b = [], None
    for _ in range(2):
        z = pb.zero_state()
        z[pb.free] = 0.01 * rng.standard_normal(pb.n_free)
        ev = pb.evaluate(z, -0.9)
        upper.append(ev.matrix)
        b = ev.residual
    one = SymmetricSolver(backend)
    one.factor(upper[0])
    one.factor(upper[1], slot=1)
    x0, x1 = one.solve(b), one.solve(b, slot=1)
    for A, x in zip(upper, (x0, x1)):
        dense = A.toarray()
        full = dense + dense.T - np.diag(np.diag(dense))
        assert np.linalg.norm(full @ x - b) < 1e-9 * np.linalg.norm(b)
    # the second set holds the factors the first would have given that matrix, bit for
    # bit (PARDISO's reproducible mode: test_pardiso_factorisations_repeat_bitwise)
    other = SymmetricSolver(backend)
    other.factor(upper[0])
    other.factor(upper[1])
    assert np.array_equal(x1, other.solve(b))
    with pytest.raises(ValueError, match="slot"):
        one.factor(upper[0], slot=2)


@pytest.mark.skipif(not pardiso_available(), reason="pypardiso/MKL not installed")
def test_single_precision_factors_are_refined_in_double():
    """PARDISO's single-precision factors (``precision='single'``) solve to single
    precision only; the default step of refinement in double brings the bordered system
    to double-precision accuracy, and the inertia is that of the double factors."""
    upper, full, b = _system()
    double = SymmetricSolver("pardiso")
    double.factor(upper)
    raw = SymmetricSolver("pardiso", precision="single", refine_steps=0)
    raw.factor(upper)
    refined = SymmetricSolver("pardiso", precision="single")
    refined.factor(upper)
    assert refined.refine_steps == 1 and double.refine_steps == 0
    relres = [np.linalg.norm(full @ s.solve(b) - b) / np.linalg.norm(b) for s in (double, raw, refined)]
    three = SymmetricSolver("pardiso", precision="single", refine_steps=3)
    three.factor(upper)
    relres.append(np.linalg.norm(full @ three.solve(b) - b) / np.linalg.norm(b))
    print(f"\nrelative residual: double {relres[0]:.1e}, single {relres[1]:.1e}, refined once {relres[2]:.1e}, "
          f"three times {relres[3]:.1e}")
    assert relres[0] < 1e-11
    assert 1e-8 < relres[1] < 1e-2  # the factors are single precision
    assert relres[2] < 1e-2 * relres[1] and relres[3] < 1e-11
    assert refined.n_refine == 1 and three.n_refine == 3
    assert raw.inertia() == refined.inertia() == double.inertia()
    # refine=False (a chord step's solve) is the unrefined solve, and is not counted as refined
    np.testing.assert_array_equal(three.solve(b, refine=False), raw.solve(b))
    assert three.n_refine == 3 and three.n_solve == 2
    # a new analysis (another pattern) and a second factor set work in single precision too
    refined.factor(upper, slot=1)
    np.testing.assert_allclose(refined.solve(b, slot=1), refined.solve(b), rtol=1e-9, atol=1e-12)


def test_single_precision_is_pardiso_only_and_checked():
    assert SymmetricSolver("superlu", precision="single").precision == "double"
    with pytest.raises(ValueError, match="precision"):
        SymmetricSolver("superlu", precision="half")


@pytest.mark.skipif(not pardiso_available(), reason="pypardiso/MKL not installed")
@pytest.mark.parametrize("precision", ["single", "double"])
def test_pardiso_factorisations_repeat_bitwise(precision):
    """PARDISO runs in conditional numerical reproducibility mode (``iparm(34)``, the
    thread count): factoring one actuator tangent again, in fresh solvers, gives the
    same solution bit for bit. Without it, on two threads, eight factorisations of a
    `coarse` tangent gave three or four different solutions (up to 1.1e-4 apart in single
    precision), and curves near the snaps took different paths from run to run; this
    test failed on that code in two of two runs."""
    pb, z = coarse_actuator_at_random_state(0)
    ev = pb.evaluate(z, pb.cavity_volume(z))
    solutions = []
    for _ in range(4):
        solver = SymmetricSolver("pardiso", precision=precision)
        solver.factor(ev.matrix)
        solver.factor(ev.matrix)  # the analysis reused, as in a Newton iteration
        solutions.append(solver.solve(ev.residual))
        solver.release()
    for x in solutions[1:]:
        assert np.array_equal(x, solutions[0])


def test_reproducible_mode_is_an_option():
    """``reproducible=False`` leaves PARDISO in MKL's default mode (``iparm(34) = 0``),
    faster on two threads but not repeatable there; the default sets it to the thread
    count. A bad value names the parameter."""
    with pytest.raises(ValueError, match="reproducible"):
        SymmetricSolver("superlu", reproducible="yes")
    if not pardiso_available():
        pytest.skip("pypardiso/MKL not installed")
    upper, full, b = _system()
    for reproducible in (True, False):
        solver = SymmetricSolver("pardiso", reproducible=reproducible)
        solver.factor(upper)
        assert bool(solver._pardiso.iparm[33] >= 1) is reproducible
        assert np.linalg.norm(full @ solver.solve(b) - b) < 1e-9 * np.linalg.norm(b)
