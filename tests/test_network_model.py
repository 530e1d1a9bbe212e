"""The network ODE against closed forms and physical invariants (both paths)."""

import numpy as np
import pytest

from actuator_fe.library import read_library
from network.batch import simulate_batch
from network.fluid import inertia_parameter
from network.graph import Topology
from network.reference import solve_reference
from network.schedule import PulseSchedule
from network.testing import linear_curves, stiff_plateau_curves, write_test_library


@pytest.fixture(scope="module")
def linear(tmp_path_factory):
    path = write_test_library(tmp_path_factory.mktemp("lib") / "linear.h5", linear_curves())
    return read_library(path).interpolator()


@pytest.fixture(scope="module")
def plateau(tmp_path_factory):
    path = write_test_library(tmp_path_factory.mktemp("lib") / "plateau.h5", stiff_plateau_curves())
    return read_library(path).interpolator()


ONE = Topology.chain(1)
UNIT = PulseSchedule(levels=[[1.0]], switch_times=[[0.0]])


@pytest.mark.parametrize("xi", [3.0, 40.0, 900.0])
@pytest.mark.parametrize("method", ["LSODA", "BDF", "Radau"])
def test_reference_closed_form_single_actuator(linear, xi, method):
    """P = dV behind one tube of constant xi, unit input: dV = 1 - exp(-xi T) (Eq. S40)."""
    r = solve_reference(linear.curves(np.array([3e-3])), ONE, conductance=[xi], schedule=UNIT,
                        n_out=201, method=method, rtol=1e-10, atol=1e-13)
    assert r.ok
    np.testing.assert_allclose(r.dV[:, 0], 1 - np.exp(-xi * r.T), atol=1e-6, rtol=0)
    np.testing.assert_allclose(r.P[:, 0], r.dV[:, 0], atol=1e-12)


@pytest.mark.parametrize("xi", [3.0, 40.0, 900.0])
def test_fast_path_closed_form_single_actuator(linear, xi):
    b = simulate_batch(linear.curves(np.array([[3e-3]])), ONE, conductance=[[xi]],
                       schedule=UNIT, n_out=201, rtol=1e-9, atol=1e-12)
    assert b.ok.all()
    np.testing.assert_allclose(b.dV[0, :, 0], 1 - np.exp(-xi * b.T), atol=1e-6, rtol=0)


def test_inertial_tube_law_closed_form(linear):
    """eps V'' + V' + xi (V - 1) = 0, V(0) = V'(0) = 0 (Eq. S31 with a flow at rest)."""
    radius = 0.79375e-3
    eps = inertia_parameter(radius)
    xi = 100.0
    r = solve_reference(linear.curves(np.array([3e-3])), ONE, conductance=[xi],
                        tube_radius_m=[radius], schedule=UNIT, n_out=401, method="Radau",
                        rtol=1e-9, atol=1e-12, inertia=True)
    root = np.sqrt(1 - 4 * eps * xi)
    l1, l2 = (-1 + root) / (2 * eps), (-1 - root) / (2 * eps)
    c1 = l2 / (l1 - l2)          # c1 + c2 = -1, l1 c1 + l2 c2 = 0
    c2 = -1 - c1
    exact = 1 + c1 * np.exp(l1 * r.T) + c2 * np.exp(l2 * r.T)
    np.testing.assert_allclose(r.dV[:, 0], exact, atol=1e-6, rtol=0)
    # differs from the inertia-free law by O(eps xi) only
    assert np.max(np.abs(r.dV[:, 0] - (1 - np.exp(-xi * r.T)))) < 2 * eps * xi


BRANCHED = Topology(actuators=("a1", "a2", "a3", "a4"),
                    tubes=(("source", "a1"), ("a1", "a2"), ("a1", "a3"), ("a3", "a4"),
                           ("source", "a4"), ("a2", "a3")))


def test_conservation_source_flow_equals_total_volume(plateau):
    xi = np.array([800.0, 300.0, 150.0, 60.0, 40.0, 500.0])
    sched = PulseSchedule.pulses([0.0, 0.3], [0.1, 0.05], [1.5, 2.5])
    r = solve_reference(plateau.curves(np.array([4e-3, 3e-3, 2e-3, 1.5e-3])), BRANCHED,
                        conductance=xi, schedule=sched, n_out=101, method="BDF",
                        rtol=1e-7, atol=1e-10, track_volumes=True)
    assert r.ok
    from_source = r.tube_volume @ BRANCHED.source_sign
    np.testing.assert_allclose(from_source, r.dV.sum(axis=1), atol=1e-9)
    assert r.dV.sum(axis=1).max() > 0.1          # something did flow in ...
    assert abs(r.dV[-1]).max() < 0.05            # ... and most of it left by T = 1


@pytest.mark.parametrize("path", ["reference", "fast"])
def test_zero_input_gives_zero_response(plateau, path):
    t = np.array([4e-3, 2.9e-3, 2.1e-3, 1.5e-3])
    sched = PulseSchedule.rectangular(0.0, 0.2)
    if path == "reference":
        r = solve_reference(plateau.curves(t), BRANCHED, conductance=np.full(6, 100.0),
                            schedule=sched, n_out=51)
        dV, K, Q = r.dV, r.K, r.Q
    else:
        b = simulate_batch(plateau.curves(t[None]), BRANCHED, conductance=np.full((1, 6), 100.0),
                           schedule=sched, n_out=51)
        dV, K, Q = b.dV, b.K, b.Q
    assert np.all(dV == 0) and np.all(K == 0) and np.all(Q == 0)


def test_symmetric_branch_responds_identically(plateau):
    top = Topology(actuators=("hub", "left", "right"),
                   tubes=(("source", "hub"), ("hub", "left"), ("hub", "right")))
    t = np.array([3e-3, 2e-3, 2e-3])
    xi = np.array([500.0, 80.0, 80.0])
    sched = PulseSchedule.rectangular(2.0, 0.15)
    r = solve_reference(plateau.curves(t), top, conductance=xi, schedule=sched, n_out=201)
    b = simulate_batch(plateau.curves(t[None]), top, conductance=xi[None], schedule=sched, n_out=201)
    for K in (r.K, b.K[0]):
        assert K[:, 1].max() > 0.05
        np.testing.assert_allclose(K[:, 1], K[:, 2], atol=1e-12)
    # and the unsymmetric split responds differently
    b2 = simulate_batch(plateau.curves(t[None]), top, conductance=[[500.0, 80.0, 20.0]],
                        schedule=sched, n_out=201)
    assert np.max(np.abs(b2.K[0, :, 1] - b2.K[0, :, 2])) > 0.05


def test_wide_tube_makes_neighbours_respond_together(linear, plateau):
    t = np.array([[3e-3, 3e-3], [3e-3, 3e-3]])
    xi = np.array([[60.0, 60000.0], [60.0, 5.0]])            # wide, then narrow 2nd tube
    sched = PulseSchedule.rectangular(1.0, 0.2)
    b = simulate_batch(linear.curves(t), Topology.chain(2), conductance=xi, schedule=sched)
    assert b.ok.all()
    wide = np.max(np.abs(b.K[0, :, 0] - b.K[0, :, 1]))
    narrow = np.max(np.abs(b.K[1, :, 0] - b.K[1, :, 1]))
    assert wide < 0.01 * b.K[0].max()
    assert narrow > 0.2 * b.K[1].max()
    s = b.summary()
    assert abs(s.T_at_max[0, 0] - s.T_at_max[0, 1]) < 0.005
    assert s.T_at_max[1, 1] > s.T_at_max[1, 0] + 0.005
    # With a non-monotone (plateau) law a wide tube equalises the pressures; the volumes
    # need not follow (two balloons on a plateau share the volume unequally).
    b = simulate_batch(plateau.curves(t), Topology.chain(2), conductance=xi, schedule=
                       PulseSchedule.rectangular(2.5, 0.2))
    assert b.ok.all()
    assert np.max(np.abs(b.P[0, :, 0] - b.P[0, :, 1])) < 0.01 * b.P[0].max()


def test_leaving_the_library_range_is_a_result_not_a_crash(plateau):
    t = np.array([[1.5e-3], [1.5e-3]])
    sched = PulseSchedule.rectangular([20.0, 1.0], 0.5)       # 20 G is far beyond the library
    b = simulate_batch(plateau.curves(t), ONE, conductance=[[500.0], [500.0]], schedule=sched)
    assert b.ok.tolist() == [False, True]
    assert "range" in b.message[0]
    assert np.isnan(b.K[0, -1]).all() and np.isfinite(b.K[1]).all()
    r = solve_reference(plateau.curves(t[0]), ONE, conductance=[500.0], schedule=sched.system(0))
    assert not r.ok and "range" in r.message
