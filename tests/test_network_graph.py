"""Topology and input schedules."""

import numpy as np
import pytest

from network.graph import Topology, TopologyError
from network.schedule import PulseSchedule, ScheduleError


def test_chain_incidence():
    top = Topology.chain(3)
    assert top.actuators == ("a1", "a2", "a3")
    assert top.tubes == (("source", "a1"), ("a1", "a2"), ("a2", "a3"))
    np.testing.assert_array_equal(top.incidence, [[1, -1, 0], [0, 1, -1], [0, 0, 1]])
    np.testing.assert_array_equal(top.source_sign, [1, 0, 0])
    np.testing.assert_array_equal(top.tube_from, [-1, 0, 1])


def test_branched_and_parallel_tubes_are_allowed():
    top = Topology(actuators=("a", "b", "c"),
                   tubes=(("source", "a"), ("a", "b"), ("a", "c"), ("c", "source"), ("a", "b")))
    np.testing.assert_array_equal(top.source_sign, [1, 0, 0, -1, 0])
    assert top.incidence[1].tolist() == [0, 1, 0, 0, 1]


@pytest.mark.parametrize("acts, tubes, match", [
    (("a", "b"), (("source", "a"),), "not connected"),
    (("a", "b"), (("source", "a"), ("b", "b")), "itself"),
    (("a",), (("source", "x"),), "unknown node 'x'"),
    (("a", "a"), (("source", "a"),), "unique"),
    (("source",), (("source", "source"),), "reserved"),
    ((), (), "at least one actuator"),
])
def test_invalid_topologies(acts, tubes, match):
    with pytest.raises(TopologyError, match=match):
        Topology(actuators=acts, tubes=tubes)


def test_rectangular_schedule_is_vectorised():
    s = PulseSchedule.rectangular([1.0, 2.0, 3.0], 0.1)
    assert s.levels.shape == (3, 2) and s.n_sys == 3
    np.testing.assert_array_equal(s.pressure([0.0, 0.05, 0.1, 0.2])[1], [2, 2, 0, 0])
    assert s.intervals(0, 1.0) == [(0.0, 0.1, 1.0), (0.1, 1.0, 0.0)]
    assert PulseSchedule.rectangular(1.0, 0.0).intervals(0, 1.0) == [(0.0, 1.0, 0.0)]


def test_pulse_train():
    s = PulseSchedule.pulses([0.1, 0.5], [0.1, 0.2], [1.0, 2.0])
    assert s.intervals(0, 1.0) == [(0.0, 0.1, 0.0), (0.1, 0.2, 1.0), (0.2, 0.5, 0.0),
                                   (0.5, 0.7, 2.0), (0.7, 1.0, 0.0)]
    with pytest.raises(ScheduleError, match="before the previous pulse ends"):
        PulseSchedule.pulses([0.1, 0.15], [0.1, 0.1], [1.0, 1.0])


@pytest.mark.parametrize("levels, times", [([[1.0, 0.0]], [[0.1, 0.2]]),
                                           ([[1.0, 0.0]], [[0.0, -0.1]]),
                                           ([[1.0]], [[0.0, 0.1]]),
                                           ([[np.nan]], [[0.0]])])
def test_invalid_schedules(levels, times):
    with pytest.raises(ScheduleError):
        PulseSchedule(levels=levels, switch_times=times)


def test_network_never_imports_the_fe_stack():
    import subprocess
    import sys
    code = ("import sys, network.batch, network.reference, network.cli_simulate, network.system, "
            "network.plot_response; bad = {'gmsh', 'skfem'} & set(sys.modules); "
            "sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
