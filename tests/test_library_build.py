"""The library build: plan, part files, resumability, parallel and Dask execution,
failures as results, CLI, leave-one-out, figures; and one coarse FE build end to end."""

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from actuator_fe import build as B
from actuator_fe.features import curve_plateau
from actuator_fe.library import RawCurve, read_library, synthetic_curves
from actuator_fe.loo import holdout_errors, leave_one_out, subset_indices, subset_study
from actuator_fe.parts import (PartFileError, find_part, fingerprint, part_name, read_part,
                               write_part)

REPO = Path(__file__).resolve().parent.parent
SIX = list(np.linspace(1.5e-3, 4.0e-3, 6))

# Attributes and meta keys that record when/how fast a build ran, not what it built.
RUN_ATTRS = {"created", "command"}


def _plan(tmp_path, thicknesses=SIX, out="lib.h5", **kw):
    return B.plan_build(out=tmp_path / out, thicknesses_m=thicknesses, source="synthetic",
                        parts_dir=tmp_path / "parts", n_grid=301, **kw)


def assert_same_library(a_path, b_path):
    """Two library files hold the same data: every dataset and attribute, time stamps
    and run measurements (wall time, memory, host) aside."""
    with h5py.File(a_path, "r") as a, h5py.File(b_path, "r") as b:
        names_a, names_b = [], []
        a.visit(names_a.append)
        b.visit(names_b.append)
        assert names_a == names_b
        keys = set(a.attrs) | set(b.attrs)
        for k in keys - RUN_ATTRS:
            assert a.attrs[k] == b.attrs[k], k
        for name in names_a:
            oa, ob = a[name], b[name]
            for k in set(oa.attrs) | set(ob.attrs):
                if k in ("DIMENSION_LIST", "REFERENCE_LIST"):
                    continue
                va, vb = oa.attrs[k], ob.attrs[k]
                if k == "meta":
                    import json
                    va, vb = (B.timing_free_meta(json.loads(v)) for v in (va, vb))
                np.testing.assert_array_equal(va, vb, err_msg=f"{name}.{k}")
            if isinstance(oa, h5py.Dataset):
                np.testing.assert_array_equal(oa[()], ob[()], err_msg=name)


# ------------------------------------------------------------------- plan ----
def test_default_thicknesses_are_every_third_of_the_papers_22():
    t22 = B.default_thicknesses(B.PAPER_COUNT)
    assert t22.size == B.PAPER_COUNT == 22 and t22[0] == 1.5e-3 and t22[-1] == 4.0e-3
    assert B.default_thicknesses().size == B.DEFAULT_COUNT == 8
    np.testing.assert_allclose(np.diff(t22), 2.5e-3 / 21)
    t = B.default_thicknesses(8)
    # every 3rd: the same part-file keys (nanometres), so a 22-build resumes from an 8-build
    assert {round(x * 1e9) for x in t} <= {round(x * 1e9) for x in t22}


@pytest.mark.parametrize("bad", [[], [1.4e-3], [4.1e-3], [np.nan]])
def test_bad_thickness_list_is_refused(bad, tmp_path):
    with pytest.raises(B.BuildError, match="thickness"):
        _plan(tmp_path, thicknesses=bad)


def test_duplicates_merge_and_order(tmp_path):
    plan = _plan(tmp_path, thicknesses=[4e-3, 2.9e-3, 0.0029, 1.5e-3])
    assert plan.thicknesses_m == (1.5e-3, 2.9e-3, 4e-3)


def test_count_and_list_are_exclusive(tmp_path):
    with pytest.raises(B.BuildError, match="either"):
        B.plan_build(out=tmp_path / "x.h5", thicknesses_m=SIX, count=3, source="synthetic")
    with pytest.raises(B.BuildError, match="count"):
        B.plan_build(out=tmp_path / "x.h5", count=1, source="synthetic")


# ------------------------------------------------------------------ parts ----
def test_part_round_trip_and_key(tmp_path):
    (c,) = synthetic_curves([2.9e-3], n_points=17)
    cfg = {"kind": "synthetic", "n_points": 17}
    key = fingerprint(cfg)
    path = write_part(tmp_path, c, key=key, config=cfg)
    assert path.name == part_name(2.9e-3, key) == part_name(0.0029, key)
    back = read_part(path, key=key)
    for name in ("volume_change_m3", "pressure_Pa", "curvature_per_m", "converged"):
        np.testing.assert_array_equal(getattr(back, name), getattr(c, name))
    assert back.stop_reason == c.stop_reason and back.meta == c.meta
    with pytest.raises(PartFileError, match="configuration"):
        read_part(path, key="0" * 16)
    # another configuration does not find it; no temporary files are left behind
    assert find_part(tmp_path, 2.9e-3, fingerprint({**cfg, "n_points": 18})) is None
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([".gitignore", path.name])


def test_a_corrupt_part_is_recomputed(tmp_path):
    plan = _plan(tmp_path, thicknesses=[2e-3, 3e-3])
    B.run_build(plan, workers=0, progress=False, log=lambda s: None)
    victim = plan.parts_dir / part_name(2e-3, plan.key)
    victim.write_bytes(b"garbage")
    report = B.run_build(plan, workers=0, progress=False, log=lambda s: None)
    assert [o.from_part for o in report.outcomes] == [False, True]
    assert read_part(victim, key=plan.key).thickness_m == 2e-3


def test_settings_change_does_not_reuse_parts(tmp_path):
    a = _plan(tmp_path, thicknesses=[2e-3])
    B.run_build(a, workers=0, progress=False, log=lambda s: None)
    b = B.BuildPlan(thicknesses_m=(2e-3,), config={**a.config, "n_points": 50}, task_fn=B.synthetic_task,
                    out=tmp_path / "b.h5", parts_dir=a.parts_dir, n_grid=301)
    assert b.key != a.key
    report = B.run_build(b, workers=0, progress=False, log=lambda s: None)
    assert report.n_reused == 0 and report.outcomes[0].curve.volume_change_m3.size == 50


# -------------------------------------------------------------- resuming ----
def test_subset_then_full_equals_uninterrupted(tmp_path):
    full = _plan(tmp_path / "a", out="lib.h5")
    B.run_build(full, workers=0, progress=False, log=lambda s: None)
    sub = _plan(tmp_path / "b", thicknesses=SIX[::2], out="lib.h5")
    r1 = B.run_build(sub, workers=0, progress=False, log=lambda s: None)
    assert r1.ok and read_library(r1.path).thickness_m.size == 3
    rest = _plan(tmp_path / "b", out="lib.h5")
    r2 = B.run_build(rest, workers=2, progress=False, log=lambda s: None)
    assert r2.n_reused == 3 and r2.ok
    assert_same_library(full.out, rest.out)


def test_killed_build_resumes_to_the_same_library(tmp_path):
    """SIGKILL a build (its whole process group) after its first finished thickness;
    the rerun keeps that part, computes the rest, and writes what an uninterrupted
    build writes."""
    script = textwrap.dedent(f"""
        import numpy as np
        from actuator_fe import build as B
        plan = B.plan_build(out={str(tmp_path / 'k' / 'lib.h5')!r}, thicknesses_m=np.linspace(1.5e-3, 4e-3, 6),
                            source="synthetic", parts_dir={str(tmp_path / 'k' / 'parts')!r}, n_grid=301,
                            options={{"delay_s": 1.5}})
        B.run_build(plan, workers=1, progress=False, log=print)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    parts = tmp_path / "k" / "parts"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(parts.glob("t*.npz")):
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)  # the coordinator only: its workers must follow
    proc.wait(timeout=30)
    time.sleep(4)  # the workers poll for their parent every 2 s
    gone = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True)
    os.killpg(proc.pid, signal.SIGKILL) if gone.stdout.strip() else None
    assert not gone.stdout.strip(), "orphan workers outlived the killed build"
    kept = list(parts.glob("t*.npz"))
    assert 1 <= len(kept) < 6, proc.stdout.read()
    assert not (tmp_path / "k" / "lib.h5").exists()
    assert not [p for p in parts.iterdir() if p.suffix == ".tmp"]
    resumed = _plan(tmp_path / "k", out="lib.h5")
    assert resumed.parts_dir == parts.parent / "parts"
    resumed = B.BuildPlan(**{**resumed.__dict__, "parts_dir": parts})
    report = B.run_build(resumed, workers=0, progress=False, log=lambda s: None)
    assert report.n_reused == len(kept) and report.ok
    ref = _plan(tmp_path / "ref", out="lib.h5")
    B.run_build(ref, workers=0, progress=False, log=lambda s: None)
    assert_same_library(ref.out, resumed.out)


# ---------------------------------------------------------- failures, log ----
def test_a_failed_thickness_is_recorded_and_retried(tmp_path):
    plan = _plan(tmp_path, options={"fail_mm": [2.5]})
    lines = []
    report = B.run_build(plan, workers=0, progress=False, log=lines.append)
    assert not report.ok and [o.thickness_m for o in report.failed] == [SIX[2]]
    lib = read_library(report.path)
    assert lib.thickness_m.size == 5
    assert lib.attrs["build"]["failed"][0]["thickness_m"] == SIX[2]
    assert any("FAILED" in s and "2.5000" in s for s in lines) and len(lines) == 1 + 6
    again = B.BuildPlan(**{**plan.__dict__, "options": {}})
    lines.clear()
    report = B.run_build(again, workers=0, progress=False, log=lines.append)
    assert report.ok and report.n_reused == 5 and len(lines) == 5 + 1 + 1
    assert read_library(report.path).thickness_m.size == 6


def test_an_unusable_curve_is_a_result_not_a_crash(tmp_path):
    c = RawCurve(thickness_m=2e-3, volume_change_m3=[0.0, 1e-9], pressure_Pa=[0.0, 10.0],
                 curvature_per_m=[0.0, 0.1], converged=[True, True], stop_reason="increment_below_minimum")
    assert "2 converged points" in B._usable(c)


def test_log_line_per_thickness(tmp_path):
    lines = []
    B.run_build(_plan(tmp_path, thicknesses=SIX[:2]), workers=0, progress=False, log=lines.append)
    assert len(lines) == 3 and lines[0].startswith("schedule: 2 task(s) coarse to fine in t")
    assert lines[1].startswith("t = 1.5000 mm: 200 points") and "stop: curvature_reached" in lines[1]


# ---------------------------------------------------------------- parallel ----
def test_workers_give_the_same_library_as_serial(tmp_path):
    a = _plan(tmp_path / "a")
    b = _plan(tmp_path / "b")
    B.run_build(a, workers=0, progress=False, log=lambda s: None)
    report = B.run_build(b, workers=2, threads=1, progress=False, log=lambda s: None)
    assert report.ok and len({o.curve.meta["pid"] for o in report.outcomes}) >= 1
    assert all(o.curve.meta["pid"] != os.getpid() for o in report.outcomes)
    assert_same_library(a.out, b.out)


@pytest.fixture(scope="module")
def local_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None,
                                       protocol="tcp", silence_logs=40)
    try:
        yield cluster
    finally:
        cluster.close()


def test_dask_cluster_synthetic(tmp_path, local_cluster):
    a = _plan(tmp_path / "a")
    b = _plan(tmp_path / "b")
    B.run_build(a, workers=0, progress=False, log=lambda s: None)
    report = B.run_build(b, scheduler=local_cluster.scheduler_address, progress=False, log=lambda s: None)
    assert report.ok and report.workers == -1
    assert_same_library(a.out, b.out)


# --------------------------------------------------------------------- CLI ----
def _cli(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "actuator_fe", "library", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("args, msg", [
    (["--thickness", "1.0"], "--thickness values must be in [1.5, 4.0] mm"),
    (["--thickness", "nan"], "--thickness values must be in [1.5, 4.0] mm"),
    (["--count", "1"], "--count must be in [2, 1000]"),
    (["--count", "1001"], "--count must be in [2, 1000]"),
    (["--thickness", *(f"{1.5 + k * 0.002:.3f}" for k in range(1001))], "--thickness takes at most 1000 values"),
    (["--thickness", *["2"] * 40000], "--thickness takes at most 1000 values (got 40000)"),
    (["--thickness", *["1.0"] * 40000], "--thickness takes at most 1000 values (got 40000)"),
    (["--thickness", "2", "5", "3", "nan"], "--thickness values must be in [1.5, 4.0] mm (got 5 nan)"),
    (["--grid", "2"], "--grid must be in [3, 100000]"),
    (["--grid", "100000000"], "--grid must be in [3, 100000]"),
    (["--workers", "-1"], "--workers"),
    (["--threads", "5000"], "--threads must be in [0, 1024]"),
    (["--out", "x.txt"], "--out"),
    (["--max-dv", "-1"], "--max-dv must be finite and > 0"),
    (["--max-dv", "inf"], "--max-dv must be finite and > 0"),
    (["--gent-stop", "0"], "--gent-stop must lie in (0, 1]"),
    (["--max-increment", "0.01"], "--max-increment must be finite and >= 0.05"),
    (["--inertia-correction", "1"], "--inertia-correction must lie in [0, 1)"),
    (["--mesh", "nonesuch", "--thickness", "2"], "--mesh must be one of"),
    (["--source", "synthetic", "--mesh", "nonesuch"], "--mesh must be one of"),
    (["--schedule-from", "nonesuch.h5"], "--schedule-from: no such library file"),
    (["--schedule-from", "pyproject.toml"], "not an HDF5 file"),
    (["--from-parts", "--count", "3"], "--from-parts writes the library from the part files' own configuration"),
    (["--from-parts", "--max-dv", "3"], "solver options cannot change it"),
    (["--thickness", "2", "3", "2"], "--thickness lists 2 more than once"),
])
def test_cli_usage_errors_are_one_line(tmp_path, args, msg):
    r = _cli("--out", str(tmp_path / "l.h5"), *args, "--no-figures")
    assert r.returncode == 2, r.stderr
    assert msg in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1



def test_cli_out_that_is_someone_elses_file_is_not_overwritten(tmp_path):
    notes = tmp_path / "notes.h5"
    notes.write_text("not a library")
    r = _cli("--out", str(notes), "--source", "synthetic", "--count", "3", "--no-figures", "--no-progress")
    assert r.returncode == 2, r.stderr
    assert "exists and is not an HDF5 library file" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert notes.read_text() == "not a library"


def test_cli_unwritable_folders_are_one_line_before_any_work(tmp_path):
    """An --out or --parts folder that cannot be made is refused before the build starts."""
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    for args, needle in ((["--out", str(blocker / "l.h5")], "--out"),
                         (["--out", str(tmp_path / "l.h5"), "--parts", str(blocker / "parts")], "--parts")):
        r = _cli(*args, "--thickness", "2", "--mesh", "coarse", "--no-figures")
        assert r.returncode == 2, r.stderr
        assert needle in r.stderr and "Traceback" not in r.stderr
        assert "cannot be created" in r.stderr or "is not a folder" in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "l.h5").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_cli_an_address_dask_cannot_parse_is_an_error_line(tmp_path):
    pytest.importorskip("distributed")
    r = _cli("--out", str(tmp_path / "l.h5"), "--scheduler", "notanaddress", "--source", "synthetic",
             "--count", "3", "--no-figures", "--no-progress")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "error: cannot reach the Dask scheduler 'notanaddress'" in r.stderr.strip().splitlines()[-1]
    # reached before anything is printed or written (it printed the schedule and made .parts)
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_out_and_figures_are_checked_before_the_build(tmp_path):
    (tmp_path / "dir.h5").mkdir()
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    for args, needle in ((["--out", str(tmp_path / "dir.h5"), "--no-figures"], "is a folder, not a library file"),
                         (["--out", str(tmp_path / "l.h5"), "--figures", str(blocker)], "--figures"),
                         (["--out", str(tmp_path / "l.h5"), "--figures", str(blocker), "--no-figures"],
                          "give --figures or --no-figures, not both")):
        r = _cli(*args, "--source", "synthetic", "--count", "3")
        assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "l.h5").exists()


def test_library_volume_cap_is_a_fingerprinted_knob(tmp_path):
    """A library build goes as far as the solver (to K = 2 or the Gent limit) unless
    capped, and the cap is part of the configuration's fingerprint."""
    from actuator_fe.solver import InflationSettings

    full = B.plan_build(out=tmp_path / "a.h5", thicknesses_m=[2e-3], preset="coarse")
    assert full.config["solver"]["max_volume_change"] == InflationSettings().max_volume_change
    capped = B.plan_build(out=tmp_path / "a.h5", thicknesses_m=[2e-3], preset="coarse",
                          settings=B.library_settings(max_volume_change=20.0))
    assert capped.config["solver"]["max_volume_change"] == 20.0 and capped.key != full.key


def test_library_gent_stop_is_a_fingerprinted_knob(tmp_path):
    """``--gent-stop`` moves the Gent check of a build (1.0: at the lock itself, as for
    `library/actuators-edges.h5`) and is part of the configuration's fingerprint."""
    from actuator_fe.solver import InflationSettings

    default = B.plan_build(out=tmp_path / "a.h5", thicknesses_m=[2e-3], preset="coarse")
    lock = B.plan_build(out=tmp_path / "a.h5", thicknesses_m=[2e-3], preset="coarse",
                        settings=B.library_settings(gent_stop_fraction=1.0))
    assert default.config["solver"]["gent_stop_fraction"] == InflationSettings().gent_stop_fraction == 0.98
    assert lock.config["solver"]["gent_stop_fraction"] == 1.0 and lock.key != default.key


def test_cli_gent_stop_volume_cap_and_inertia_correction_reach_the_written_library(tmp_path):
    pytest.importorskip("gmsh")
    out = tmp_path / "l.h5"
    r = _cli("--mesh", "coarse", "--thickness", "2", "--max-dv", "0.2", "--gent-stop", "1.0", "--workers", "0",
             "--inertia-correction", "0", "--rescue-gent-limit", "none", "--max-increment", "0.5", "--no-figures",
             "--no-progress", "--out", str(out))
    assert r.returncode == 0, r.stderr
    solver = read_library(out).attrs["solver"]
    assert solver["max_increment"] == 0.5  # the solver's before the twenty-sixth session (0.4 now)
    assert "rescue_gent_limit" not in solver  # 'none': rescue everywhere, the earlier solver (and its keys)
    assert solver["gent_stop_fraction"] == 1.0 and solver["max_volume_change"] == 0.2
    assert "inertia_correction" not in solver  # 0: off, the earlier solver (and its keys)


def test_settings_added_later_keep_older_keys_until_used(tmp_path):
    """The line-search settings and the mesh's reference thickness are left out of the
    configuration while they have the values that reproduce the older solver and
    meshes, so the keys of parts built before they existed stay valid; used, they count."""
    plain = B.fe_config("coarse", B.library_settings(line_search="residual", rescue_line_searches=("residual",),
                                                     retry_after_exhausted=True, factor_precision="double"))
    assert not ({"line_search", "line_search_ratio", "line_search_steps", "rescue_line_searches", "stall_accept_tol",
                 "retry_after_stall", "retry_after_exhausted", "factor_precision"}
                & set(plain["solver"]))
    assert "reference_thickness_m" not in plain["mesh"]
    projected = B.fe_config("coarse", B.library_settings(line_search="projected"))
    assert projected["solver"]["line_search"] == "projected"
    assert fingerprint(projected) != fingerprint(plain)
    assert B.fe_config("library-plain")["mesh"]["reference_thickness_m"] == 1.5e-3
    assert B.fe_config("library")["mesh"]["reference_thickness_m"] == 2.75e-3
    relaxed = B.fe_config("coarse", B.library_settings(stall_accept_tol=1e-4))
    assert relaxed["solver"]["stall_accept_tol"] == 1e-4 and fingerprint(relaxed) != fingerprint(plain)
    assert B.fe_config("coarse")["solver"]["retry_after_exhausted"] is False  # today's default counts
    assert B.fe_config("coarse")["solver"]["factor_precision"] == "single"
    # the rescue's Gent limit: today's default counts; None (the solver before) is left out
    assert B.fe_config("coarse")["solver"]["rescue_gent_limit"] == 0.97
    assert "rescue_gent_limit" not in B.fe_config("coarse", B.library_settings(rescue_gent_limit=None))["solver"]
    # PARDISO's reproducible mode changes rounding only: never in the key, either way
    for reproducible in (True, False):
        assert "reproducible" not in B.fe_config("coarse", B.library_settings(reproducible=reproducible))["solver"]


def test_cli_synthetic_build_with_figures(tmp_path):
    out = tmp_path / "lib" / "actuators.h5"
    r = _cli("--source", "synthetic", "--count", "5", "--out", str(out), "--workers", "2")
    assert r.returncode == 0, r.stderr
    # stderr is a pipe here: plain progress lines, not the tqdm bar's redraws
    assert "library: 5/5 thicknesses done" in r.stderr and "\r" not in r.stderr
    assert r.stderr.count("t = ") == 5 and "peak RSS" in r.stderr
    lib = read_library(out)
    assert lib.attrs["source"] == "synthetic" and "actuator_fe library" in lib.attrs["command"]
    figs = sorted(p.name for p in (out.parent / "figures").glob("*.png"))
    assert figs == ["family_normalised.png", "family_si.png", "leave_one_out.png",
                    "plateau_and_range.png", "surfaces.png"]
    assert (out.parent / ".parts" / ".gitignore").read_text().strip().endswith("*")
    r2 = _cli("--source", "synthetic", "--count", "5", "--out", str(out), "--no-figures")
    assert r2.returncode == 0 and "5 kept, 0 computed" in r2.stderr


# ------------------------------------------------------------ leave-one-out ----
def _affine_in_t(ts, n=400):
    rows_P, rows_K = [], []
    dV = np.linspace(0, 2.0, n)
    for t in ts:
        s = t * 1e3
        rows_P.append((0.5 + 0.2 * s) * np.tanh(dV / 0.1) + 0.05 * s * dV)
        rows_K.append((1.2 - 0.1 * s) * dV)
    return np.asarray(ts), dV, np.array(rows_P), np.array(rows_K)


def test_leave_one_out_is_exact_for_curves_affine_in_t():
    errs = leave_one_out(*_affine_in_t(np.linspace(1.5e-3, 4e-3, 7)))
    assert len(errs) == 5
    assert max(e.P_rel for e in errs) < 1e-12 and max(e.K_rel for e in errs) < 1e-12


def test_holdout_error_of_a_quadratic_in_t_matches_the_interpolation_error():
    """P = a(dV) t^2: linear interpolation between t0 and t1 errs by a (t - t0)(t1 - t) ."""
    t = np.linspace(1.5e-3, 4e-3, 5)
    dV = np.linspace(0, 1, 101)
    a = 1.0 + dV
    P = (t[:, None] * 1e3) ** 2 * a[None, :]
    K = np.tile(dV, (t.size, 1))
    (e,) = holdout_errors(t, dV, P, K, [0, 1, 3, 4])
    h = (t[3] - t[1]) * 1e3 / 2
    expect = h * h * a.max()
    assert e.P_abs == pytest.approx(expect, rel=1e-9)
    assert e.P_rel == pytest.approx(expect / np.ptp(P[2]), rel=1e-9) and e.K_rel < 1e-12


def test_subset_indices_keep_both_ends():
    assert subset_indices(22, 3) == list(range(0, 22, 3))
    assert subset_indices(22, 2) == list(range(0, 22, 2)) + [21]
    errs = subset_study(*_affine_in_t(np.linspace(1.5e-3, 4e-3, 22)), 3)
    assert len(errs) == 22 - 8


def test_holdout_uses_the_common_valid_range():
    t, dV, P, K = _affine_in_t(np.linspace(1.5e-3, 4e-3, 3))
    P[0, 300:] = K[0, 300:] = np.nan  # the left neighbour ends early
    (e,) = holdout_errors(t, dV, P, K, [0, 2])
    assert e.dV_checked == pytest.approx(dV[299]) and e.dV_max == pytest.approx(dV[-1])


# --------------------------------------------------------- FE, end to end ----
def _fe_ready():
    try:
        import actuator_fe.meshing as m
        import actuator_fe.solver  # noqa: F401
    except ImportError as exc:
        return f"FE stage not importable: {exc}"
    if not hasattr(m, "build_actuator_mesh"):
        return "actuator_fe.meshing.build_actuator_mesh missing"
    return ""


COARSE = [1.5e-3, 2.75e-3, 4.0e-3]
#: Volume range of the CI build: enough to pass every thickness's plateau onset.
CI_MAX_DV = 4.0


@pytest.fixture(scope="module")
def coarse_build(tmp_path_factory, local_cluster):
    """A coarse FE library of three thicknesses: two of them computed on a Dask
    LocalCluster, the third by a local worker process resuming from those parts."""
    reason = _fe_ready()
    if reason:
        pytest.skip(reason)
    root = tmp_path_factory.mktemp("coarse")
    lines = []
    settings = B.library_settings(max_volume_change=CI_MAX_DV)
    dask_plan = B.plan_build(out=root / "dask.h5", thicknesses_m=COARSE[::2], preset="coarse",
                             parts_dir=root / "parts", settings=settings)
    dask_report = B.run_build(dask_plan, scheduler=local_cluster.scheduler_address, progress=False,
                              log=lines.append)
    plan = B.plan_build(out=root / "lib" / "actuators.h5", thicknesses_m=COARSE, preset="coarse",
                        parts_dir=root / "parts", command="pytest coarse build", settings=settings)
    report = B.run_build(plan, workers=1, threads=1, progress=False, log=lines.append)
    return dask_report, report, lines


def test_coarse_fe_build_through_dask_then_local(coarse_build):
    dask_report, report, lines = coarse_build
    assert dask_report.ok, B.summary_table(dask_report)
    assert report.ok, B.summary_table(report)
    assert report.n_reused == 2 and not report.outcomes[1].from_part
    assert len(lines) == (1 + 2) + (1 + 3)  # schedule and thickness lines of both runs
    lib = read_library(report.path)
    np.testing.assert_allclose(lib.thickness_m, COARSE)
    assert lib.attrs["source"] == "fe" and lib.attrs["mesh"]["preset"] == "coarse"
    assert lib.attrs["solver"]["residual_tol"] > 0 and "ecoflex" in lib.attrs["materials"]
    assert lib.attrs["command"] == "pytest coarse build"
    assert all(s["n_dofs"] > 0 for s in lib.attrs["mesh"]["sizes"])
    for c in lib.raw:
        assert c.meta["n_dofs"] > 0 and c.stop_reason


def _plateaus(lib):
    return np.array([curve_plateau(c).pressure_Pa for c in lib.raw])


def _K_at(lib, dV):
    return lib.interpolator().curves(lib.thickness_m).curvature(np.full(lib.thickness_m.shape, dV))


def test_coarse_fe_library_trends(coarse_build):
    """Physics of the paper: thicker tops give a higher plateau and bend less per volume."""
    lib = read_library(coarse_build[1].path)
    plateau = _plateaus(lib)
    assert np.all(np.isfinite(plateau)) and np.all(np.diff(plateau) > 0), plateau
    dV = 0.5 * lib.dV_max.min()
    assert np.all(np.diff(_K_at(lib, dV)) < 0)
    from actuator_fe.library import default_library_path
    shipped_path = default_library_path()
    if shipped_path.is_file():  # loosely like the shipped (library-preset) library
        shipped = read_library(shipped_path)
        s_plateau = np.interp(lib.thickness_m, shipped.thickness_m, _plateaus(shipped))
        np.testing.assert_allclose(plateau, s_plateau, rtol=0.25)
        assert np.all(np.diff(_K_at(shipped, dV)) < 0)


@pytest.mark.parametrize("n", [1, 2, 3, 8, 22])
def test_tasks_start_in_refinement_order(n):
    order = B.refinement_order(n)
    assert sorted(order) == list(range(n)) and order[: min(n, 2)] == [0, n - 1][: min(n, 2)]
    if n == 22:  # after 5 tasks the largest gap is at most a quarter of the range (+1)
        first = sorted(order[:5])
        assert max(np.diff(first)) <= 6


# ----------------------------------------------------------------- plateau ----
def test_plateau_is_the_first_local_maximum_when_there_is_one():
    from actuator_fe.features import plateau_pressure
    dv = np.linspace(0, 3, 301)
    p = dv * np.exp(-dv) + 0.02 * dv ** 2  # a maximum between dv = 1 and 2, then a dip
    pl = plateau_pressure(dv, p)
    i = np.argmax(p[:200])
    assert pl.kind == "local maximum" and pl.pressure_Pa == p[i] and pl.volume_change_m3 == dv[i]


def test_a_small_late_step_down_is_not_the_plateau():
    """A local snap of the skin late on a rising curve (p falls by 0.05 %, as at t =
    2.571 mm, dV = 27.37) leaves the plateau at the slope onset; a dip of 2 % there is a
    limit point."""
    from actuator_fe.features import plateau_pressure
    dv = np.linspace(0, 4, 4001)
    onset = plateau_pressure(dv, np.tanh(dv))
    for depth, kind in ((5e-4, onset.kind), (2e-2, "local maximum")):
        p = np.tanh(dv)
        p[3001:3011] -= depth * p[3000]  # a step down after dv = 3, then on above p[3000]
        pl = plateau_pressure(dv, p)
        assert pl.kind == kind
        assert pl.volume_change_m3 == (onset.volume_change_m3 if kind == onset.kind else dv[3000])


def test_plateau_of_a_monotone_curve_is_the_slope_onset():
    """p = tanh(dv): dp/dv = sech^2(dv) falls to 5 % at dv = acosh(sqrt(20))."""
    from actuator_fe.features import plateau_pressure
    dv = np.linspace(0, 4, 4001)
    pl = plateau_pressure(dv, np.tanh(dv))
    x = np.arccosh(np.sqrt(20.0))
    assert pl.kind.startswith("slope below 5") and pl.volume_change_m3 == pytest.approx(x, abs=2e-3)
    assert pl.pressure_Pa == pytest.approx(np.tanh(x), abs=1e-4)
    assert np.isnan(plateau_pressure(dv[:500], np.tanh(dv[:500])).pressure_Pa)


GENTLE_SYSTEM = """
name = "ci-gentle"
[input]
pressure_kPa = 5.0
duration_s = 2.5
[model]
tube_law = "minor-loss"
t_max_s = 25.0
[[actuator]]
name = "thick"
thickness_mm = 4.0
[[actuator]]
name = "thin"
thickness_mm = 1.5
[[tube]]
from = "source"
to = "thick"
length_cm = 10.0
radius_mm = 0.381
[[tube]]
from = "thick"
to = "thin"
length_cm = 10.0
radius_mm = 0.381
"""


def test_network_simulates_on_the_coarse_fe_library(coarse_build, tmp_path):
    """End to end: the network reads the freshly built FE library. 5 kPa stays below
    every plateau, so the response stays inside the CI build's volume range."""
    import json

    system = tmp_path / "gentle.toml"
    system.write_text(GENTLE_SYSTEM)
    r = subprocess.run([sys.executable, "-m", "network", "simulate", str(system), "--out", str(tmp_path / "o"),
                        "--library", str(coarse_build[1].path)], capture_output=True, text=True, cwd=REPO,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    resp = json.loads((tmp_path / "o" / "response.json").read_text())
    thick, thin = resp["actuators"]
    assert resp["ok"] and thick["K_max"] > 0 and thin["K_max"] > thick["K_max"]


def test_from_parts_writes_the_library_with_the_stored_configuration(tmp_path):
    plan = _plan(tmp_path, thicknesses=SIX[:3])
    B.run_build(plan, workers=0, progress=False, log=lambda s: None)
    again = B.plan_from_parts(out=tmp_path / "again.h5", parts_dir=plan.parts_dir, n_grid=301)
    assert again.key == plan.key and again.thicknesses_m == plan.thicknesses_m
    report = B.run_build(again, workers=0, progress=False, log=lambda s: None)
    assert report.ok and report.n_reused == 3
    # same content as the build that computed them (its command aside)
    B.run_build(B.BuildPlan(**{**plan.__dict__, "out": tmp_path / "first.h5"}), workers=0,
                progress=False, log=lambda s: None)
    assert_same_library(tmp_path / "first.h5", tmp_path / "again.h5")
    with pytest.raises(B.BuildError, match="no part files"):
        B.plan_from_parts(out=tmp_path / "x.h5", parts_dir=tmp_path / "empty")


def test_cli_sigterm_to_the_parent_alone_stops_its_workers(tmp_path):
    """`kill PID` (docker stop, systemd) reaches the coordinating process only: it must
    not wait for the workers' thicknesses to finish."""
    import signal
    import time

    script = tmp_path / "slow_build.py"
    script.write_text(
        "import sys\n"
        "import actuator_fe.build as b\n"
        "from actuator_fe.__main__ import main\n"
        "plain = b.plan_build\n"
        "b.plan_build = lambda **kw: plain(**{**kw, 'options': {'delay_s': 60}})\n"
        "if __name__ == '__main__':\n"
        "    sys.exit(main(sys.argv[1:]))\n")
    child = subprocess.Popen([sys.executable, str(script), "library", "--source", "synthetic", "--thickness", "2", "3",
                              "--workers", "2", "--threads", "1", "--out", str(tmp_path / "l.h5"), "--no-figures",
                              "--no-progress"], cwd=REPO, stderr=subprocess.PIPE, text=True)
    assert "schedule:" in child.stderr.readline()  # the plan is made and the workers start
    time.sleep(3)
    t0 = time.monotonic()
    child.send_signal(signal.SIGTERM)
    err = child.communicate(timeout=60)[1]
    assert child.returncode == 130 and "interrupted" in err, err
    assert time.monotonic() - t0 < 20  # not the 60 s of a worker's thickness
    assert not (tmp_path / "l.h5").exists()


def test_limit_threads_after_numba_started_lets_later_compilations_run(tmp_path):
    """`inflate --threads 1` on a cold numba cache died with numba's "Cannot set
    NUMBA_NUM_THREADS to a different value once the threads have been launched": the
    variable was changed after numba had read it, and numba re-reads its environment
    before every compilation. Here numba's pool is started with 2 threads (set in the
    environment, whatever the machine's CPUs), the threads are limited to 1, and a new
    function is compiled (no cache)."""
    script = textwrap.dedent("""
        import numba, numpy as np
        from actuator_fe.build import limit_threads

        @numba.njit(parallel=True)
        def total(x):
            s = 0.0
            for i in numba.prange(x.size):
                s += x[i]
            return s

        total(np.ones(8))  # the pool runs
        limit_threads(1)

        @numba.njit
        def later(x):  # compiled after the limit: numba reloads its configuration
            return x + 1

        print(later(1), numba.get_num_threads())
    """)
    env = dict(os.environ, NUMBA_NUM_THREADS="2", NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["2", "1"]


def test_build_progress_into_a_log_is_plain_lines(capsys):
    progress = B._Progress(8, 2, True, None)  # stderr captured: not a terminal
    progress.step()
    progress.line("a log line")
    progress.close()
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = err.splitlines()
    assert re.fullmatch(r"library: 3/8 thicknesses done, \d+\.\d min, about \d+\.\d min left", lines[0])
    assert lines[1] == "a log line"


def test_build_progress_on_a_terminal_is_the_tqdm_bar(capsys, monkeypatch):
    monkeypatch.setattr(B, "is_terminal", lambda stream: True)
    progress = B._Progress(2, 0, True, None)
    progress.step()
    progress.step()
    progress.close()
    err = capsys.readouterr().err
    assert "library: 100%" in err and "2/2" in err and "thicknesses done" not in err


def test_cli_will_not_replace_a_shipped_library_by_another_build(tmp_path, monkeypatch, capsys):
    """`python -m actuator_fe library` into the shipped library folder: a file there is
    replaced only by a build of its own configuration (`make library`'s check too), and
    no build draws over another library's figures (in any folder)."""
    import actuator_fe.library as L
    from actuator_fe.__main__ import main
    from actuator_fe.library import file_sha256

    folder = tmp_path / "library"
    folder.mkdir()
    shipped = folder / "actuators.h5"
    monkeypatch.setattr(L, "default_library_path", lambda: shipped)
    common = ["--source", "synthetic", "--workers", "0", "--no-progress"]
    assert main(["library", *common, "--count", "3", "--out", str(shipped)]) == 0  # the "shipped" build
    sha = file_sha256(shipped)
    capsys.readouterr()
    assert main(["library", *common, "--count", "2", "--out", str(shipped)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "built with another configuration" in err
    assert main(["library", *common, "--count", "3", "--grid", "50", "--out", str(shipped)]) == 2  # another grid
    assert file_sha256(shipped) == sha
    assert main(["library", *common, "--count", "3", "--out", str(shipped)]) == 0  # its own configuration
    other = folder / "mine.h5"
    capsys.readouterr()
    assert main(["library", *common, "--count", "2", "--out", str(other)]) == 2
    assert "holds the figures of actuators.h5" in capsys.readouterr().err
    assert main(["library", *common, "--count", "2", "--out", str(other), "--figures", str(folder / "figures")]) == 2
    assert not other.exists()
    assert (folder / "figures" / ".library").read_text() == "actuators.h5\n"
    assert main(["library", *common, "--count", "2", "--out", str(other), "--figures", str(tmp_path / "f")]) == 0
