"""The start order of a library build's tasks (actuator_fe.schedule)."""

import dataclasses

import numpy as np
import pytest

from actuator_fe import build as B
from actuator_fe.library import synthetic_curves, write_library
from actuator_fe.schedule import expected_makespan, expected_task_times, longest_first

# Task times [s] of the eighth session's build, by thickness (1.5 .. 4.0 mm, 8 steps).
EIGHTH_BUILD_S = [353.9, 653.5, 799.3, 181.7, 204.2, 309.5, 459.2, 480.4]
EIGHT = list(np.linspace(1.5e-3, 4.0e-3, 8))


def test_makespan_of_list_scheduling_by_hand():
    # two workers: 3 | 3, then 2 -> first free (3 + 2), 2 -> the other (3 + 2), 2 -> 5 + 2
    assert expected_makespan([3, 3, 2, 2, 2], 2) == 7
    assert expected_makespan([1, 1, 2], 2) == 3  # the long one last: 1 + 2 | 1
    assert expected_makespan([2, 1, 1], 2) == 2  # longest first: 2 | 1 + 1
    assert expected_makespan([5, 1, 1], 4) == 5
    assert expected_makespan([], 2) == 0
    with pytest.raises(ValueError, match="workers"):
        expected_makespan([1.0], 0)


def test_the_eighth_builds_wall_time_and_what_longest_first_would_have_taken():
    # refinement order started 1.5, 4.0, 2.571, 3.286, 1.857, 2.214, 2.929, 3.643 mm: one
    # worker ran 353.9 + 181.7 + 653.5 + 204.2 + 459.2 = 1852.5 s (the build took 1854.5 s),
    # the other 480.4 + 309.5 + 799.3 = 1589.2 s
    refinement = [EIGHTH_BUILD_S[i] for i in B.refinement_order(8)]
    assert expected_makespan(refinement, 2) == pytest.approx(1852.5)
    lpt = [EIGHTH_BUILD_S[i] for i in longest_first(EIGHTH_BUILD_S)]
    # 799.3 + 459.2 + 309.5 + 181.7 | 653.5 + 480.4 + 353.9 + 204.2
    assert expected_makespan(lpt, 2) == pytest.approx(1749.7)


def test_longest_first_breaks_ties_by_index():
    assert longest_first([1.0, 3.0, 3.0, 2.0]) == [1, 2, 3, 0]


def _timed_library(path, thicknesses, seconds, preset="library", source="fe"):
    curves = [dataclasses.replace(c, meta={"wall_time_s": s})
              for c, s in zip(synthetic_curves(thicknesses, n_points=50), seconds)]
    return write_library(path, curves, provenance={"source": source, "mesh": {"preset": preset}})


def test_expected_times_interpolate_in_thickness_and_need_the_same_preset(tmp_path):
    lib = _timed_library(tmp_path / "old.h5", [1.5e-3, 2.5e-3, 4.0e-3], [100.0, 300.0, 150.0])
    got = expected_task_times(lib, [1.5e-3, 2.0e-3, 3.25e-3, 4.0e-3], "library")
    np.testing.assert_allclose(got, [100.0, 200.0, 225.0, 150.0])
    assert expected_task_times(lib, [2.0e-3], "coarse") is None
    assert expected_task_times(lib, [2.0e-3], "library", source="synthetic") is None
    untimed = _timed_library(tmp_path / "untimed.h5", [1.5e-3, 4.0e-3], [100.0, None])
    assert expected_task_times(untimed, [2.0e-3], "library") is None  # one usable time
    assert expected_task_times(tmp_path / "missing.h5", [2.0e-3], "library") is None
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    assert expected_task_times(tmp_path / "junk.h5", [2.0e-3], "library") is None


def test_a_plan_starts_longest_first_from_the_earlier_build(tmp_path):
    out = tmp_path / "lib.h5"
    _timed_library(out, EIGHT, EIGHTH_BUILD_S, source="synthetic")  # the plan's source
    plan = B.plan_build(out=out, thicknesses_m=EIGHT, source="synthetic", parts_dir=tmp_path / "parts")
    started = [t.thickness_m for t in plan.tasks()]
    assert started == [EIGHT[i] for i in (2, 1, 7, 6, 0, 5, 4, 3)]
    line = plan.schedule_line(plan.tasks(), 2)
    assert "longest first" in line and "29.2 min wall on 2 worker(s)" in line
    plain = B.plan_build(out=out, thicknesses_m=EIGHT, source="synthetic", parts_dir=tmp_path / "parts",
                         schedule_from=None)
    assert [t.thickness_m for t in plain.tasks()] == [EIGHT[i] for i in B.refinement_order(8)]
    assert "coarse to fine" in plain.schedule_line(plain.tasks(), 2)


def test_the_start_order_does_not_change_the_library(tmp_path):
    from tests.test_library_build import assert_same_library

    timed = _timed_library(tmp_path / "times.h5", EIGHT, EIGHTH_BUILD_S, source="synthetic")
    a = B.plan_build(out=tmp_path / "a.h5", thicknesses_m=EIGHT, source="synthetic",
                     parts_dir=tmp_path / "pa", n_grid=301, schedule_from=timed)
    b = B.plan_build(out=tmp_path / "b.h5", thicknesses_m=EIGHT, source="synthetic",
                     parts_dir=tmp_path / "pb", n_grid=301, schedule_from=None)
    assert a.start_order() != b.start_order()
    B.run_build(a, workers=0, progress=False, log=lambda s: None)
    B.run_build(b, workers=0, progress=False, log=lambda s: None)
    assert_same_library(tmp_path / "a.h5", tmp_path / "b.h5")


def test_expected_times_need_the_thicknesses_in_order(tmp_path):
    with pytest.raises(B.BuildError, match="sorted and distinct"):
        B.BuildPlan(thicknesses_m=(2.0e-3, 1.5e-3), config={"kind": "synthetic"}, task_fn=B.synthetic_task,
                    out=tmp_path / "l.h5", parts_dir=tmp_path / "p", expected_s=(1.0, 2.0))
