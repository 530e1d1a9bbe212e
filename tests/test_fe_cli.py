"""The FE command lines. `python -m actuator_fe inflate`: bad arguments and bad mesh
files give one line and exit 2 before anything is written; a short run on the committed
coarse mesh writes the curves with units, the figure and the ParaView series, and a
rerun replaces them. `meshes` and `library_report`: bad input is one line too."""

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from actuator_fe.__main__ import main


@pytest.mark.parametrize("argv, needle", [
    (["--thickness", "5", "--mesh", "coarse"], "--thickness must be in [1.5, 4.0] mm"),
    (["--thickness", "1.0", "--mesh", "coarse"], "--thickness must be in [1.5, 4.0] mm"),
    (["--thickness", "2.0", "--mesh", "bogus"], "--mesh must be one of"),
    (["--thickness", "2.0", "--mesh", "coarse", "--max-dv", "-1"], "--max-dv must be finite and > 0"),
    (["--thickness", "2.0", "--mesh", "coarse", "--max-dv", "inf"], "--max-dv must be finite and > 0"),
    (["--thickness", "2.0", "--mesh", "coarse", "--k-stop", "inf"], "--k-stop must be finite and > 0"),
    (["--thickness", "2.0", "--mesh", "coarse", "--threads", "-1"], "--threads must be in [0, 1024]"),
    (["--thickness", "2.0", "--mesh", "coarse", "--threads", "100000"], "--threads must be in [0, 1024]"),
    (["--thickness", "2.0", "--mesh", "coarse", "--gent-stop", "1.5"], "--gent-stop must lie in (0, 1]"),
    (["--thickness", "2.0", "--mesh", "coarse", "--inertia-correction", "-1"],
     "--inertia-correction must lie in [0, 1)"),
    (["--thickness", "2.0", "--mesh", "coarse", "--snap-search", "exact"],
     "--snap-search must be 'merit' or 'residual'"),
    (["--thickness", "2.0", "--mesh", "coarse", "--retry-exhausted", "maybe"],
     "--retry-exhausted must be 'yes' or 'no'"),
    (["--thickness", "2.0", "--mesh", "coarse", "--factor-precision", "half"],
     "--factor-precision must be 'single' or 'double'"),
    (["--thickness", "2.0", "--mesh", "coarse", "--reproducible", "sometimes"],
     "--reproducible must be 'yes' or 'no'"),
    (["--thickness", "2.0", "--mesh", "coarse", "--rescue-gent-limit", "1.5"],
     "--rescue-gent-limit must be 'none' or a number in [0, 1]"),
    (["--thickness", "2.0", "--mesh", "coarse", "--rescue-gent-limit", "soon"],
     "--rescue-gent-limit must be 'none' or a number in [0, 1]"),
])
def test_bad_arguments(tmp_path, capsys, argv, needle):
    rc = main(["inflate", *argv, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()  # refused before the folder is made


MESHES = Path(__file__).resolve().parent.parent / "meshes"


def _mesh_copy(tmp_path, name="actuator_t4.0_half_coarse", sidecar=True, edit=None):
    dst = tmp_path / "m" / f"{name}.msh"
    dst.parent.mkdir(exist_ok=True)
    text = (MESHES / f"{name}.msh").read_text()
    dst.write_text(edit(text) if edit else text)
    if sidecar is True:
        shutil.copy(MESHES / f"{name}.json", dst.with_suffix(".json"))
    elif sidecar:
        dst.with_suffix(".json").write_text(sidecar)
    return dst


@pytest.mark.parametrize("make, extra, needle", [
    (lambda d: _mesh_copy(d, sidecar=False), [], "has no sidecar actuator_t4.0_half_coarse.json"),
    (lambda d: _mesh_copy(d, sidecar="{not json"), [], "its .json sidecar is not valid JSON"),
    (lambda d: _mesh_copy(d, edit=lambda t: "garbage\n"), [], "cannot be read"),
    (lambda d: _mesh_copy(d, edit=lambda t: t[:3000]), [], "cannot be read"),
    (lambda d: _mesh_copy(d), ["--thickness", "1.5"], "--thickness 1.5 mm disagrees with --mesh"),
    (lambda d: _mesh_copy(d), ["--full"], "is a half model: give --half"),
    (lambda d: _mesh_copy(d, "actuator_t4.0_full_coarse"), [], "is a full model: give --full"),
    (lambda d: _mesh_copy(d, "shell_octant_ratio1.5_level1"), [], "is not an actuator mesh"),
    (lambda d: (d / "dir.msh").mkdir() or d / "dir.msh", [], "is not a file"),
])
def test_bad_mesh_files(tmp_path, capsys, make, extra, needle):
    mesh = make(tmp_path)
    argv = ["inflate", "--thickness", "4.0", "--mesh", str(mesh), "--out", str(tmp_path / "o"), "--max-dv", "0.05"]
    rc = main(argv[:2] + extra[1:] + argv[3:] if extra[:1] == ["--thickness"] else argv + extra)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "o").exists()


def test_a_mesh_file_with_its_sidecar_runs_as_the_committed_mesh(tmp_path):
    mesh = _mesh_copy(tmp_path)
    for name, m in (("file", str(mesh)), ("preset", "coarse")):
        assert main(["inflate", "--thickness", "4", "--mesh", m, "--out", str(tmp_path / name),
                     "--max-dv", "0.05", "--no-progress"]) == 0
    file_, preset = (json.loads((tmp_path / n / "curves.json").read_text()) for n in ("file", "preset"))
    assert file_["n_dofs"] == preset["n_dofs"] and file_["volume_factor"] == 2
    assert file_["curves"]["pressure_Pa"] == preset["curves"]["pressure_Pa"]


def test_unwritable_out(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc = main(["inflate", "--thickness", "4", "--mesh", "coarse", "--out", str(blocker / "sub")])
    assert rc == 2
    assert "--out" in capsys.readouterr().err


def test_short_run_writes_curves(tmp_path):
    out = tmp_path / "run"
    rc = main(["inflate", "--thickness", "4.0", "--mesh", "coarse", "--out", str(out), "--max-dv", "0.3",
               "--vtu", "--no-progress"])
    assert rc == 0
    with open(out / "curves.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {"volume_change_m3", "pressure_Pa", "curvature_per_m", "dV", "P", "K"} <= set(rows[0])
    assert float(rows[0]["volume_change_m3"]) == 0.0
    assert float(rows[-1]["dV"]) == pytest.approx(0.3)
    doc = json.loads((out / "curves.json").read_text())
    assert doc["stop_reason"] == "max_volume_reached" and doc["success"]
    assert (out / "curves.png").stat().st_size > 1000
    pvd = (out / "vtu" / "inflation.pvd").read_text()
    assert pvd.count("<DataSet") == len(rows)
    # Each step's cells carry J and the Gent lock fraction: the largest over the Ecoflex
    # is the curve's recorded one, the Elite's is 0, and J's mean over each material is 1
    # (the Ecoflex's constraint holds against every P1 pressure, the constant among them;
    # locally J moves, by 0.15 at the coarse mesh's channel corners at dV 0.3).
    import meshio

    for k in (0, len(rows) - 1):
        vtu = meshio.read(out / "vtu" / f"inflation_{k:04d}.vtu")
        cells, x, tets = vtu.cell_data, vtu.points, vtu.cells_dict["tetra"]
        volume = np.abs(np.einsum("ij,ij->i", np.cross(x[tets[:, 1]] - x[tets[:, 0]], x[tets[:, 2]] - x[tets[:, 0]]),
                                  x[tets[:, 3]] - x[tets[:, 0]])) / 6.0
        ecoflex = cells["material"][0] == 0
        lock, J = cells["gent_fraction"][0], cells["J"][0]
        assert lock[ecoflex].max() == pytest.approx(doc["curves"]["gent_lock_fraction"][k], rel=1e-9, abs=1e-15)
        assert np.all(lock[~ecoflex] == 0.0) and np.all(J > 0.0)
        for part, tol in ((ecoflex, 1e-7), (~ecoflex, 1e-5)):
            assert abs(np.sum(J[part] * volume[part]) / np.sum(volume[part]) - 1.0) < tol
    assert doc["curves"]["gent_lock_fraction"][-1] > 1e-3


def test_a_rerun_replaces_the_previous_series(tmp_path):
    out = tmp_path / "run"
    base = ["inflate", "--thickness", "4.0", "--mesh", "coarse", "--out", str(out), "--vtu", "--no-progress"]
    assert main(base + ["--max-dv", "0.3"]) == 0
    first = sorted(p.name for p in (out / "vtu").iterdir())
    (out / "notes.txt").write_text("mine")
    assert main(base + ["--max-dv", "0.05"]) == 0
    second = sorted(p.name for p in (out / "vtu").iterdir())
    assert len(second) < len(first)  # the first run's extra steps are gone
    pvd = (out / "vtu" / "inflation.pvd").read_text()
    assert pvd.count("<DataSet") == len(second) - 1
    assert (out / "notes.txt").read_text() == "mine"
    assert not list(out.rglob(".*.tmp"))


def test_an_interrupted_rerun_keeps_the_previous_results(monkeypatch, tmp_path, capsys):
    import actuator_fe.solver as solver

    out = tmp_path / "run"
    base = ["inflate", "--thickness", "4.0", "--mesh", "coarse", "--out", str(out), "--vtu", "--no-progress"]
    assert main(base + ["--max-dv", "0.05"]) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    plain = solver.inflate

    def interrupted(tagged, materials, settings, progress=None, on_step=None):
        def one_step(problem, z, info):  # the new run's series starts, then Ctrl-C
            on_step(problem, z, info)
            raise KeyboardInterrupt
        return plain(tagged, materials, settings, progress=progress, on_step=one_step)

    monkeypatch.setattr(solver, "inflate", interrupted)
    assert main(base + ["--max-dv", "0.3"]) == 130
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before and not (out / ".inflate-partial").exists()
    fresh = tmp_path / "fresh"
    assert main(["inflate", "--thickness", "4.0", "--mesh", "coarse", "--out", str(fresh / "a" / "b"), "--vtu",
                 "--no-progress"]) == 130
    assert not fresh.exists()  # an interrupted first run leaves none of the folders it made
    monkeypatch.setattr(solver, "inflate", plain)
    import actuator_fe.plot_curves as plot_curves

    def dying_png(*a, **k):  # Ctrl-C while the new curves are being written
        raise KeyboardInterrupt

    monkeypatch.setattr(plot_curves, "save_curves_png", dying_png)
    assert main(base + ["--max-dv", "0.3"]) == 130
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_a_ctrl_c_inside_a_compiled_kernel_is_an_interruption(monkeypatch, tmp_path, capsys):
    """numba hands a KeyboardInterrupt on as a SystemError caused by it."""
    import actuator_fe.solver as solver

    def interrupted_inflate(*a, **k):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("CPUDispatcher(...) returned a result with an exception set") from exc

    monkeypatch.setattr(solver, "inflate", interrupted_inflate)
    rc = main(["inflate", "--thickness", "4.0", "--mesh", "coarse", "--out", str(tmp_path / "o"), "--no-progress"])
    assert rc == 130 and capsys.readouterr().err.strip().endswith("interrupted")


# ------------------------------------------------------- meshes, library_report -----
def test_meshes_bad_out_and_clashing_names(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    for argv, needle in ((["--out", str(blocker / "x"), "--thickness", "2"], "--out"),
                         (["--out", "", "--thickness", "2"], "--out must not be empty"),
                         (["--out", str(tmp_path / "m"), "--thickness", "2.0", "2.0000001"],
                          "--thickness 2 and 2.0000001 mm would both be written to actuator_t2.0_half_coarse.msh"),
                         (["--out", str(tmp_path / "m"), "--thickness", "nan"], "--thickness must be in")):
        assert main(["meshes", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "m").exists()


def test_writable_folder_tries_a_file(tmp_path):
    """os.access says yes to root everywhere; /proc takes no files."""
    from actuator_fe.cli_base import UsageError, writable_folder

    assert writable_folder(tmp_path / "new", "--out") == tmp_path / "new"
    assert list((tmp_path / "new").iterdir()) == []  # the probe leaves nothing
    if Path("/proc/self").is_dir():
        with pytest.raises(UsageError, match="--out /proc is not writable"):
            writable_folder("/proc", "--out")
        with pytest.raises(UsageError, match=r"^--out /proc/x/y cannot be created: /proc is not writable \(creating"):
            writable_folder("/proc/x/y", "--out")


@pytest.fixture(scope="module")
def small_library(tmp_path_factory):
    from actuator_fe.library import write_synthetic_library

    return write_synthetic_library(tmp_path_factory.mktemp("lib") / "syn.h5")


def _report(argv, capsys):
    from actuator_fe.library_report import main as report_main

    rc = report_main(argv)
    return rc, capsys.readouterr()


def test_library_report_bad_files_are_one_line(tmp_path, capsys, small_library):
    import h5py

    (tmp_path / "text.h5").write_text("not hdf5")
    (tmp_path / "folder.h5").mkdir()
    no_raw = tmp_path / "no_raw.h5"
    shutil.copy(small_library, no_raw)
    with h5py.File(no_raw, "a") as f:
        del f["raw/001"]
    for path, needle in ((tmp_path / "missing.h5", "not found"), (tmp_path / "text.h5", "not an HDF5 file"),
                         (tmp_path / "folder.h5", "is a folder"),
                         (no_raw, "are not the rows of /thickness")):
        rc, cap = _report([str(path)], capsys)
        assert rc == 2 and len(cap.err.strip().splitlines()) == 1 and needle in cap.err, cap.err
    rc, cap = _report([str(small_library)], capsys)
    assert rc == 0 and "Valid ranges" in cap.out


def test_sigterm_stops_an_inflation_as_ctrl_c_does(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "o"
    child = subprocess.Popen([sys.executable, "-m", "actuator_fe", "inflate", "--thickness", "4", "--mesh", "coarse",
                              "--out", str(out), "--vtu", "--no-progress", "--threads", "1"],
                             stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / ".inflate-partial" / "vtu" / "inflation.pvd").exists() and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    child.send_signal(signal.SIGTERM)
    err = child.communicate(timeout=120)[1]
    assert child.returncode == 130 and err.strip().endswith("interrupted"), err
    assert not out.exists()  # the folder this run made, with its partial series, is gone


@pytest.mark.parametrize("argv, prog", [(["library", "--bogus"], "python -m actuator_fe library"),
                                        (["inflate", "--thickness", "2", "--out", "o", "--bogus", "x"], "python -m actuator_fe inflate")])
def test_an_unknown_argument_is_named_with_its_command(argv, prog, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and err.startswith(f"{prog}: error: unrecognized arguments: --bogus"), err
    assert len(err.splitlines()) == 1


def test_progress_into_a_log_is_plain_lines(capsys):
    # stderr captured (not a terminal): no tqdm redraws with carriage returns, a line per 10 steps
    from actuator_fe.cli_inflate import _progress_bar
    bar, update = _progress_bar(2.0, True)
    assert bar is None
    for step in range(1, 21):
        update({"step": step, "dV": 0.1 * step, "pressure_Pa": 1e4, "K": 0.01 * step, "iterations": 2})
    err = capsys.readouterr().err
    assert "\r" not in err
    assert err.splitlines() == [f"inflate: step {s}, dV {0.1 * s:.3f}, P 0.515, K {0.01 * s:.3f}, 2 its"
                                for s in (10, 20)]
