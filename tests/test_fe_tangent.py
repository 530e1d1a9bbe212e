"""The bordered tangent (material, coupling, load stiffness H and volume gradient g)
against central finite differences of the residual; the cavity volume against
finite differences too."""

import numpy as np
import pytest

from actuator_fe.assembly import MixedProblem
from actuator_fe.kernels import HAVE_NUMBA, LANES, mixed_tangent, stiffness_uu
from actuator_fe.materials import Gent, NeoHookean, point_response
from fe_helpers import coarse_actuator_at_random_state, cube_patch


def _problem():
    tm = cube_patch(n=1, distort=0.0)
    mats = {"ecoflex": Gent(shear_modulus_Pa=1.0, locking_parameter=5.0),
            "elite": NeoHookean(shear_modulus_Pa=3.0, bulk_modulus_Pa=50.0)}
    return MixedProblem(tm, mats)


def _random_state(pb, seed=1):
    rng = np.random.default_rng(seed)
    z = pb.zero_state()
    z[pb.free] = 0.03 * rng.standard_normal(pb.n_free)
    z[pb.n_u:] = rng.standard_normal(pb.n_p + 1)
    return z


def test_tangent_matches_finite_differences():
    pb = _problem()
    z = _random_state(pb)
    ev = pb.evaluate(z, 0.5)
    assert ev.admissible
    upper = ev.matrix.toarray()
    A = upper + upper.T - np.diag(np.diag(upper))
    h = 1e-6
    A_fd = np.zeros_like(A)
    for j in range(pb.n_free):
        zp, zm = z.copy(), z.copy()
        zp[pb.free[j]] += h
        zm[pb.free[j]] -= h
        A_fd[:, j] = (pb.evaluate(zp, 0.5, False).residual - pb.evaluate(zm, 0.5, False).residual) / (2 * h)
    err = np.abs(A - A_fd).max() / np.abs(A).max()
    print(f"bordered tangent vs FD: max relative error {err:.2e} ({pb.n_free} unknowns)")
    assert err < 1e-7
    # the border is -g and the p_c diagonal is an explicit zero
    assert upper[-1, -1] == 0.0


def test_volume_gradient_matches_finite_differences():
    pb = _problem()
    z = _random_state(pb, seed=2)
    ev = pb.evaluate(z, 0.0)
    upper = ev.matrix.toarray()
    g = -upper[:-1, -1]
    h = 1e-6
    g_fd = np.zeros(pb.n_free - 1)
    for j in range(pb.n_free - 1):
        zp, zm = z.copy(), z.copy()
        zp[pb.free[j]] += h
        zm[pb.free[j]] -= h
        g_fd[j] = (pb.cavity_volume(zp) - pb.cavity_volume(zm)) / (2 * h)
    assert np.abs(g - g_fd).max() < 1e-8 * np.abs(g).max()


def test_residual_is_the_gradient_of_the_lagrangian():
    pb = _problem()
    z = _random_state(pb, seed=3)
    ev = pb.evaluate(z, 0.5, tangent=False)
    h = 1e-6
    grad = np.zeros(pb.n_free)
    for j in range(pb.n_free):
        zp, zm = z.copy(), z.copy()
        zp[pb.free[j]] += h
        zm[pb.free[j]] -= h
        grad[j] = (pb.evaluate(zp, 0.5, False).energy - pb.evaluate(zm, 0.5, False).energy) / (2 * h)
    err = np.abs(grad - ev.residual).max() / np.abs(ev.residual).max()
    print(f"residual vs FD gradient of the Lagrangian: max relative error {err:.2e}")
    assert err < 1e-7
    if HAVE_NUMBA:  # else both sides take the numpy path
        pb.fused_kernels = False
        assert abs(pb.evaluate(z, 0.5, False).energy - ev.energy) < 1e-12 * abs(ev.energy)


def test_undeformed_volume_of_cube_faces():
    pb = _problem()
    # the three loaded faces of the unit cube, normals out of the solid: V = -|cube|
    assert abs(pb.cavity_volume(pb.zero_state()) + 1.0) < 1e-13


def test_fused_kernel_equals_numpy_path():
    pb = _problem()
    z = _random_state(pb, seed=4)
    ea = pb.evaluate(z, 0.5)
    pb.fused_kernels = False
    eb = pb.evaluate(z, 0.5)
    a, b = ea.matrix, eb.matrix
    assert np.abs((a - b).toarray()).max() < 1e-12 * np.abs(b.toarray()).max()
    assert np.abs(ea.residual - eb.residual).max() < 1e-12 * np.abs(eb.residual).max()
    assert abs(ea.volume - eb.volume) < 1e-13 * abs(eb.volume)


@pytest.mark.skipif(not HAVE_NUMBA, reason="the compiled kernel needs numba")
@pytest.mark.parametrize("n_elements", [1, LANES - 1, LANES, LANES + 1, 3 * LANES + 5])
def test_batched_tangent_kernel_gives_each_element_its_own_block(n_elements):
    """`mixed_tangent` runs over batches of `LANES` elements: whatever the element
    count (a partial last batch included), each element gets the block of the numpy
    path (`point_response` and `stiffness_uu`), and an element's block does not depend
    on its position in a batch (the elements reversed give the rows reversed, bit for
    bit)."""
    rng = np.random.default_rng(n_elements)
    E, Q = n_elements, 5
    F = np.eye(3)[:, :, None, None] + 0.15 * rng.standard_normal((3, 3, E, Q))
    p = rng.standard_normal((E, Q))
    w = rng.uniform(0.5, 1.0, (E, Q))
    grads = rng.standard_normal((10, 3, E, Q))
    pvalues = rng.uniform(0.0, 1.0, (4, E, Q))
    material = Gent(shear_modulus_Pa=1.0, locking_parameter=5.0)
    i1bar = np.einsum("ij...,ij...->...", F, F) / np.cbrt(np.linalg.det(np.moveaxis(F, (0, 1), (-2, -1)))) ** 2
    _, d1, d2 = material.energy_derivatives(i1bar)
    assert np.all(d2 > 0)  # the Gent term is exercised
    iu, ju = np.triu_indices(30)
    kuu, kup = mixed_tangent(F, p, d1, d2, w, grads, pvalues, iu, ju)
    resp = point_response(material, F, p)
    ref_uu = stiffness_uu(resp.tangent * w, grads)[:, iu, ju]
    ref_up = np.einsum("cJeq,nJeq,aeq->enca", resp.cof * w, grads, pvalues).reshape(E, 30, 4)
    assert kuu.shape == (E, iu.size) and kup.shape == (E, 30, 4)
    assert np.abs(kuu - ref_uu).max() < 1e-12 * np.abs(ref_uu).max()
    assert np.abs(kup - ref_up).max() < 1e-12 * np.abs(ref_up).max()
    r = slice(None, None, -1)
    kuu_r, kup_r = mixed_tangent(F[:, :, r], p[r], d1[r], d2[r], w[r], grads[:, :, r], pvalues[:, r], iu, ju)
    assert np.array_equal(kuu_r, kuu[r]) and np.array_equal(kup_r, kup[r])


def test_fused_residual_equals_numpy_path_at_a_large_deformation():
    pb = _problem()
    z = _random_state(pb, seed=5)
    z[pb.free] *= 2.0  # 6 % strains
    ea = pb.evaluate(z, 0.5, tangent=False)
    pb.fused_kernels = False
    eb = pb.evaluate(z, 0.5, tangent=False)
    assert ea.admissible and eb.admissible
    assert np.abs(ea.residual - eb.residual).max() < 1e-12 * np.abs(eb.residual).max()
    assert abs(ea.gent_fraction - eb.gent_fraction) < 1e-13 and eb.gent_fraction > 0.1
    assert abs(ea.min_J - eb.min_J) < 1e-14


def test_chunked_scatter_sums_like_bincount_and_never_splits_a_target():
    from actuator_fe.kernels import scatter_add, scatter_bounds

    rng = np.random.default_rng(7)
    pos = np.sort(rng.integers(0, 50, size=2000))
    keep = rng.permutation(3000)[:2000]
    values = rng.standard_normal(3000)
    bounds = scatter_bounds(pos, n_chunks=16)
    assert bounds[0] == 0 and bounds[-1] == pos.size and np.all(np.diff(bounds) > 0)
    inner = bounds[1:-1]
    assert np.all(pos[inner] != pos[inner - 1])  # a target lies in one chunk only
    data = np.zeros(50)
    scatter_add(data, values, keep, pos, bounds)
    expected = np.bincount(pos, weights=values[keep], minlength=50)
    assert np.allclose(data, expected, rtol=1e-13, atol=1e-13)
    try:
        scatter_bounds(pos[::-1])
    except ValueError as exc:
        assert "sorted" in str(exc)
    else:
        raise AssertionError("unsorted pos accepted")


def test_cavity_kernel_returns_the_scaled_upper_entries_on_request():
    from actuator_fe.kernels import HAVE_NUMBA, cavity_terms

    if not HAVE_NUMBA:
        return
    pb = _problem()
    z = _random_state(pb, seed=6)
    U = pb.nodal_displacement(z)
    Uf = np.transpose(U[pb.cav_nodes], (0, 2, 1))
    args = (pb.cav_values, pb.cav_grads, Uf, pb.cav_X, pb.cav_normals, pb.cav_dA, pb.origin)
    V, g, H = cavity_terms(*args, order=2)
    nd = 3 * pb.cav_nodes.shape[0]
    iu, ju = np.triu_indices(nd)
    V2, g2, Hu = cavity_terms(*args, order=2, pairs=(iu, ju), scale=-2.5)
    assert V2 == V and np.array_equal(g2, g)
    assert np.array_equal(Hu, -2.5 * H.reshape(-1, nd, nd)[:, iu, ju])
    assert np.abs(H).max() > 0


def test_cavity_terms_need_only_the_facets_own_six_functions():
    # the four functions of a facet's element that vanish on the facet contribute
    # nothing to V, g and H (Nanson: cof(F) N takes only tangential derivatives)
    from actuator_fe.assembly import element_functions_on_facets
    from actuator_fe.cavity import cavity_volume_terms

    pb = _problem()
    z = _random_state(pb, seed=7)
    U = pb.nodal_displacement(z)
    _, values, grads, nodes10 = element_functions_on_facets(pb.mesh, np.asarray(pb.tagged.boundary("cavity")))
    common = (pb.cav_X, pb.cav_normals, pb.cav_dA, pb.origin)

    def global_terms(vals, grd, nodes):
        V, g, H = cavity_volume_terms(vals, grd, np.transpose(U[nodes], (0, 2, 1)), *common, order=2)
        dofs = (3 * nodes.T[:, :, None] + np.arange(3)).reshape(nodes.shape[1], -1)
        gg = np.bincount(dofs.ravel(), weights=g.ravel(), minlength=pb.n_u)
        nd = dofs.shape[1]
        HH = np.zeros((pb.n_u, pb.n_u))
        np.add.at(HH, (np.repeat(dofs, nd, axis=1).ravel(), np.tile(dofs, (1, nd)).ravel()), H.ravel())
        return V, gg, HH

    V10, g10, H10 = global_terms(values, grads, nodes10)
    V6, g6, H6 = global_terms(pb.cav_values, pb.cav_grads, pb.cav_nodes)
    assert pb.cav_nodes.shape[0] == 6
    assert abs(V6 - V10) <= 1e-14 * abs(V10)
    assert np.abs(g6 - g10).max() <= 1e-13 * np.abs(g10).max()
    assert np.abs(H6 - H10).max() <= 1e-13 * np.abs(H10).max()
    assert np.abs(H10).max() > 0


def test_tangent_from_a_residual_evaluations_point_data_is_the_same_matrix():
    from actuator_fe.kernels import HAVE_NUMBA

    pb = _problem()
    z = _random_state(pb, seed=8)
    full = pb.evaluate(z, 0.4, tangent=True)
    res = pb.evaluate(z, 0.4, tangent=False)
    assert res.matrix is None and (res.points is not None) == HAVE_NUMBA
    completed = pb.with_tangent(res, z, 0.4)
    assert completed.points is None
    assert np.array_equal(completed.residual, full.residual)
    assert np.array_equal(completed.matrix.indices, full.matrix.indices)
    assert np.array_equal(completed.matrix.data, full.matrix.data)
    assert pb.with_tangent(full, z, 0.4) is full


def test_evaluation_does_not_depend_on_the_thread_count():
    """The compiled kernels give the same residual, volume, energy and matrix bit for bit
    on one thread and on several (the library build runs one per worker; `inflate` on
    a laptop several). The cavity volume was once summed inside the parallel kernel,
    a numba reduction whose rounding followed the thread count."""
    import numba

    if not HAVE_NUMBA or numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs numba with at least two threads")
    pb, z = coarse_actuator_at_random_state(3, pressures=False)
    v = 1.01 * pb.cavity_volume(z)
    before = numba.get_num_threads()
    evs = []
    try:
        for n in (1, min(4, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(n)
            evs.append(pb.evaluate(z, v, tangent=True))
    finally:
        numba.set_num_threads(before)
    one, many = evs
    assert one.volume == many.volume and one.energy == many.energy
    assert np.array_equal(one.residual, many.residual)
    assert np.array_equal(one.matrix.data, many.matrix.data)
