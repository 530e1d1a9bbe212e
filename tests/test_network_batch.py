"""The fast batched path against the reference path, and the response summary."""

import numpy as np
import pytest

from actuator_fe.library import read_library, synthetic_curves
from network.batch import simulate_batch, summarize
from network.graph import Topology
from network.kernel import hermite
from network.reference import solve_reference
from network.schedule import PulseSchedule
from network.testing import stiff_plateau_curves, write_test_library


@pytest.fixture(scope="module")
def interp(tmp_path_factory):
    path = write_test_library(tmp_path_factory.mktemp("lib") / "plateau.h5",
                              stiff_plateau_curves(np.linspace(1.5e-3, 4e-3, 5)))
    return read_library(path).interpolator()


def test_kernel_hermite_is_the_library_interpolant(tmp_path):
    lib = read_library(write_test_library(tmp_path / "syn.h5", synthetic_curves([1.5e-3, 4e-3])))
    curves = lib.interpolator().curves(np.array([1.5e-3, 2.2e-3, 4e-3]))
    rng = np.random.default_rng(0)
    for j in range(3):
        last = int(round(curves.dV_max[j] / curves.grid_step))
        x = np.concatenate([rng.uniform(0, curves.dV_max[j], 200), [0.0, curves.dV_max[j], -5e-4]])
        ours = np.array([hermite(curves.P_values[j], curves.P_slopes[j], curves.grid_start,
                                 curves.grid_step, last, v) for v in x])
        dV = np.zeros((x.size, 3))
        dV[:, j] = x
        np.testing.assert_allclose(ours[:, 0], curves.pressure(dV)[:, j], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(ours[:, 1], curves.pressure_slope(dV)[:, j], rtol=1e-9, atol=1e-10)


def _random_chains(rng, n):
    t = rng.uniform(1.5e-3, 4e-3, (n, 4))
    xi = 10 ** rng.uniform(np.log10(31.4), np.log10(62863), (n, 4))
    sched = PulseSchedule.rectangular(rng.uniform(0.5, 3.0, n), rng.uniform(0.02, 0.25, n))
    return t, xi, sched


def test_fast_path_matches_reference_on_random_chains(interp):
    rng = np.random.default_rng(2024)
    n = 3
    t, xi, sched = _random_chains(rng, n)
    batch = simulate_batch(interp.curves(t), Topology.chain(4), conductance=xi, schedule=sched,
                           n_out=201)
    assert batch.K.shape == (n, 201, 4) and batch.Q.shape == (n, 201, 4)
    for i in range(n):
        ref = solve_reference(interp.curves(t[i]), Topology.chain(4), conductance=xi[i],
                              schedule=sched.system(i), n_out=201, method="LSODA",
                              rtol=1e-7, atol=1e-10)
        assert ref.ok and batch.ok[i], (ref.message, batch.message[i])
        assert np.max(np.abs(ref.K - batch.K[i])) <= 1e-3
        assert np.max(np.abs(ref.dV - batch.dV[i])) <= 1e-3


def test_fast_path_matches_reference_minor_loss_branched(interp):
    top = Topology(actuators=("a", "b", "c"),
                   tubes=(("source", "a"), ("a", "b"), ("a", "c"), ("b", "c")))
    length = np.array([[0.05, 0.2, 0.4, 0.3], [0.1, 0.1, 0.1, 0.6]])
    radius = np.array([[0.381e-3, 0.381e-3, 0.254e-3, 0.79375e-3],
                       [0.381e-3, 0.79375e-3, 0.381e-3, 0.254e-3]])
    t = np.array([[4e-3, 2.9e-3, 1.5e-3], [2e-3, 3e-3, 4e-3]])
    sched = PulseSchedule(levels=[[3.09, 0.0, 1.5, 0.0], [2.0, 0.0, 0.0, 0.0]],
                          switch_times=[[0.0, 0.1, 0.3, 0.4], [0.0, 0.05, 0.05, 0.05]])
    batch = simulate_batch(interp.curves(t), top, tube_length_m=length, tube_radius_m=radius,
                           tube_law="minor-loss", schedule=sched, n_out=201)
    for i in range(2):
        ref = solve_reference(interp.curves(t[i]), top, tube_length_m=length[i],
                              tube_radius_m=radius[i], tube_law="minor-loss",
                              schedule=sched.system(i), n_out=201, method="BDF",
                              rtol=1e-6, atol=1e-9)
        assert ref.ok and batch.ok[i]
        assert np.max(np.abs(ref.K - batch.K[i])) <= 1e-3
        np.testing.assert_allclose(batch.Q[i], ref.Q, atol=1e-2 * np.abs(ref.Q).max())


def test_batch_response_system_view(interp):
    b = simulate_batch(interp.curves(np.full((2, 2), 3e-3)), Topology.chain(2),
                       conductance=[[100.0, 50.0], [200.0, 30.0]],
                       schedule=PulseSchedule.rectangular([1.0, 1.5], 0.1), n_out=11)
    r = b.system(1)
    assert r.actuator_names == ("a1", "a2") and r.K.shape == (11, 2)
    np.testing.assert_array_equal(r.K, b.K[1])
    assert r.P_in[0] == 1.5 and r.P_in[-1] == 0.0


def test_summary_of_a_parabola_is_exact():
    T = np.linspace(0, 1, 101)
    peaks = np.array([[0.3137, 0.5], [0.71, 0.05]])
    K = 1.0 - 4.0 * (T[None, :, None] - peaks[:, None, :]) ** 2    # (2, 101, 2)
    s = summarize(T, K, threshold=0.0)
    np.testing.assert_allclose(s.T_at_max, peaks, atol=1e-12)
    np.testing.assert_allclose(s.K_max, 1.0, atol=1e-12)
    # K > 0 where |T - peak| < 0.5, clipped to [0, 1]
    exact = np.minimum(peaks + 0.5, 1) - np.maximum(peaks - 0.5, 0)
    np.testing.assert_allclose(s.time_above, exact, atol=1e-3)


def test_summary_refines_a_smooth_peak_and_threshold_broadcasts():
    T = np.linspace(0, 1, 501)
    K = np.exp(-((T - 0.4321) / 0.05) ** 2)[None, :, None] * np.array([1.0, 0.5])[None, None, :]
    s = summarize(T, K, threshold=np.array([0.5, 0.25]))
    np.testing.assert_allclose(s.T_at_max, 0.4321, atol=1e-4)
    np.testing.assert_allclose(s.K_max, [[1.0, 0.5]], rtol=1e-4)
    width = 2 * 0.05 * np.sqrt(np.log(2))                  # full width at half maximum
    np.testing.assert_allclose(s.time_above, width, rtol=1e-4)
    assert s.K_max.shape == (1, 2)


def test_summary_ignores_nan_after_a_stop():
    T = np.linspace(0, 1, 11)
    K = np.linspace(0, 1, 11)[:, None].copy()
    K[6:] = np.nan
    s = summarize(T, K, threshold=0.25)
    assert s.K_max[0] == pytest.approx(0.5) and s.T_at_max[0] == pytest.approx(0.5)
    assert s.time_above[0] == pytest.approx(0.25)


def test_summary_does_not_overshoot_at_a_kink():
    """Flat top ending in a drop (the first actuator at the end of the pulse)."""
    T = np.linspace(0, 1, 1001)
    K = np.where(T <= 0.1, 0.69 * (1 - np.exp(-T / 0.01)), 0.69 * np.exp(-(T - 0.1) / 0.02))
    s = summarize(T, K[:, None])
    assert s.K_max[0] <= K.max() + 1e-12 and s.K_max[0] == pytest.approx(0.69, abs=1e-4)
    assert abs(s.T_at_max[0] - 0.1) <= 1e-3


def test_python_fallback_of_the_kernel_agrees(interp):
    """Without numba the same kernel runs as Python: check that path on a small case."""
    from network import kernel
    if not kernel.HAVE_NUMBA:
        pytest.skip("numba absent: the main tests already ran the Python kernel")
    from network.batch import curve_arrays
    top = Topology.chain(2)
    curves = interp.curves(np.array([[3e-3, 2e-3]]))
    sched = PulseSchedule.rectangular(1.5, 0.1)
    jit = simulate_batch(curves, top, conductance=[[300.0, 60.0]], schedule=sched, n_out=21,
                         rtol=1e-4, atol=1e-7)
    d = curve_arrays(curves, 1, 2)
    T = np.linspace(0, 1, 21)
    out = [np.empty((1, 21, 2)) for _ in range(3)] + [np.empty((1, 21, 2)), np.empty((1, 21))]
    status, t_stop, steps, rej = (np.zeros(1, np.int64), np.zeros(1), np.zeros(1, np.int64),
                                  np.zeros(1, np.int64))
    kernel.integrate_batch.py_func(d["Pv"], d["Ps"], d["Kv"], d["Ks"], d["g0"], d["gh"], d["nl"],
                                   -1e-3, d["dv_max"], top.tube_from.astype(np.int64),
                                   top.tube_to.astype(np.int64), np.array([[300.0, 60.0]]),
                                   np.zeros((1, 2)), sched.levels.copy(), sched.switch_times.copy(),
                                   T, 1e-4, 1e-7, 0.0, 100000, *out, status, t_stop, steps, rej)
    assert status[0] == 0 and steps[0] == jit.n_steps[0]
    np.testing.assert_allclose(out[2], jit.K, rtol=1e-12, atol=1e-14)


def _tree_with_a_fork_and_a_loop(n=18):
    """Chains from the source, one actuator feeding three (fill in the factors), one loop."""
    names = tuple(f"a{k + 1}" for k in range(n))
    tubes = [("source", "a1")] + [(names[k - 1], names[k]) for k in range(1, 6)]
    tubes += [("a3", "a7"), ("a3", "a8")] + [(names[k - 1], names[k]) for k in range(8, 12)]
    tubes += [("source", "a13")] + [(names[k - 1], names[k]) for k in range(13, n)] + [("a12", "a18")]
    return Topology(actuators=names, tubes=tuple(tubes))


def test_large_network_factors_on_its_pattern_with_the_dense_bits(interp):
    """From PATTERN_FROM_ACTUATORS actuators on, the kernel factors W on its sparsity
    pattern; the result must be the dense factorisation's bit for bit (here against
    the Python kernel forced onto the dense path) and match the reference integrator."""
    from network import kernel
    from network.batch import curve_arrays
    if not kernel.HAVE_NUMBA:
        pytest.skip("numba absent: one path only")
    top = _tree_with_a_fork_and_a_loop()
    n = top.n_act
    assert n >= kernel.PATTERN_FROM_ACTUATORS
    rng = np.random.default_rng(5)
    t = rng.uniform(1.5e-3, 4e-3, (1, n))
    xi = 10 ** rng.uniform(2.5, 3.5, (1, top.n_tube))
    sched = PulseSchedule.rectangular(1.2, 0.1)
    jit = simulate_batch(interp.curves(t), top, conductance=xi, schedule=sched, n_out=41,
                         rtol=1e-4, atol=1e-7)
    assert jit.ok[0]
    d = curve_arrays(interp.curves(t), 1, n)
    T = np.linspace(0, 1, 41)
    out = [np.empty((1, 41, n)) for _ in range(3)] + [np.empty((1, 41, top.n_tube)), np.empty((1, 41))]
    status, t_stop, steps, rej = (np.zeros(1, np.int64), np.zeros(1), np.zeros(1, np.int64),
                                  np.zeros(1, np.int64))
    limit = kernel.PATTERN_FROM_ACTUATORS
    kernel.PATTERN_FROM_ACTUATORS = 10 ** 9  # the Python kernel reads it at call time: dense
    try:
        kernel.integrate_batch.py_func(d["Pv"], d["Ps"], d["Kv"], d["Ks"], d["g0"], d["gh"], d["nl"],
                                       -1e-3, d["dv_max"], top.tube_from.astype(np.int64),
                                       top.tube_to.astype(np.int64), xi, np.zeros((1, top.n_tube)),
                                       sched.levels.copy(), sched.switch_times.copy(),
                                       T, 1e-4, 1e-7, 0.0, 100000, *out, status, t_stop, steps, rej)
    finally:
        kernel.PATTERN_FROM_ACTUATORS = limit
    assert status[0] == 0 and steps[0] == jit.n_steps[0]
    np.testing.assert_array_equal(out[2], jit.K)
    ref = solve_reference(interp.curves(t[0]), top, conductance=xi[0], schedule=sched.system(0),
                          n_out=41, method="LSODA", rtol=1e-7, atol=1e-10)
    assert ref.ok and np.max(np.abs(ref.K - jit.K[0])) <= 1e-3
