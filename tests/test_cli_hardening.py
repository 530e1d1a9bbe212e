"""Bad input to the design and network commands: one line on stderr, exit status 2, and
no stray or mixed files (the review of the twenty-first session)."""

import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

from actuator_fe.library import LibraryFormatError, read_library, write_synthetic_library
from design.__main__ import main as design_main
from network.__main__ import main as network_main

EXAMPLES = Path(__file__).resolve().parent.parent / "network" / "examples"
SMALL = ('thickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\nT_max = [0.12, 0.3]\n'
         'population = 6\nmax_generations = 2\nrestarts = 0\nmode = "physical"\n')


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return write_synthetic_library(tmp_path_factory.mktemp("lib") / "synthetic.h5")


def _one_line_error(capsys, needle):
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert re.search(needle, err), err
    return err


def _target(tmp_path, text, name="small"):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


# ------------------------------------------------------------------- design -----
@pytest.mark.parametrize("extra, needle", [
    ('name = ".."\n', "not starting with '.'"),
    ("sigma0 = true\n", "sigma0"),
    ("[bounds]\nlength_cm = [\"0.1\", \"200\"]\n", "bounds.length_cm"),
    ("[bounds]\nlength_cm = [1e-300, 1e300]\n", r"bounds.length_cm must lie within"),
    ("population = 100000\n", "population must be at most"),
    ("description = 5\n", "description must be a string"),
    ("tube_radius_mm = 12.0\n", r"tube_radius_mm must be one value in \(0, 10\]"),
    ("[bounds]\nP_input = [6000, 6001]\n", r"bounds.P_input must lie within .*got \[6000.0, 6001.0\]"),
    ("[bounds]\nT_input = [0, 2]\n", r"bounds.T_input must lie within \[0, 1\] .*got \[0.0, 2.0\]"),
    ("[bounds]\nT_input = [0.5, 0.2]\n", r"bounds.T_input must be \[lower, upper\] with lower < upper, got"),
    ("tube_radius_mm = 20\n", r"tube_radius_mm must be .*got 20.0$"),
    ("reynolds_limit = -1\n", "reynolds_limit must be a positive number"),
    ("reynolds_limit = \"laminar\"\n", "reynolds_limit must be a positive number"),
    ("reynolds_limit = inf\n", "reynolds_limit must be a positive number"),
])
def test_bad_target_values(tmp_path, capsys, library, extra, needle):
    text = (extra + SMALL) if not extra.startswith("[") else SMALL + extra
    text = text if "population = 100000" not in extra else SMALL.replace("population = 6\n", "") + extra
    path = _target(tmp_path, text)
    assert design_main(["run", str(path), "--library", str(library), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, needle)
    assert not (tmp_path / "o").exists()


def test_unreadable_targets(tmp_path, capsys, library):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"name = \"x\xff\"\n")
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    for path, needle in ((binary, "not valid TOML"), (folder, "is not a file")):
        assert design_main(["run", str(path), "--library", str(library), "--out", str(tmp_path / "o")]) == 2
        _one_line_error(capsys, needle)


def test_override_that_breaks_the_target_names_file_and_flag(tmp_path, capsys, library):
    path = _target(tmp_path, SMALL + "xi_map = \"linear\"\n[bounds]\nlength_cm = [0, 200]\n")
    assert design_main(["run", str(path), "--library", str(library), "--xi-map", "log",
                        "--out", str(tmp_path / "o")]) == 2
    err = _one_line_error(capsys, "--xi-map log")
    assert str(path) in err and "bounds.length_cm" in err


@pytest.mark.parametrize("bad", ["population = -5", "population = 6.5", "max_generations = 0"])
def test_a_bad_value_in_the_file_is_refused_even_when_a_flag_replaces_it(tmp_path, capsys, library, bad):
    """It ran: the command line's --population / --max-generations hid the file's value."""
    key = bad.split()[0]
    text = "\n".join(line for line in SMALL.splitlines() if not line.startswith(key)) + "\n" + bad + "\n"
    path = _target(tmp_path, text)
    assert design_main(["run", str(path), "--library", str(library), "--population", "6",
                        "--max-generations", "2", "--out", str(tmp_path / "o")]) == 2
    err = _one_line_error(capsys, rf"{key} must .* in the target file")
    assert str(path) in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("make_out, needle", [
    (lambda d: (d / "a-file").write_text("x") and d / "a-file", "exists and is not a folder"),
    (lambda d: (d / "b-file").write_text("x") and d / "b-file" / "sub", "cannot be created"),
    (lambda d: "", "--out must not be empty"),
])
def test_bad_out_folders(tmp_path, capsys, library, make_out, needle):
    path = _target(tmp_path, SMALL)
    out = make_out(tmp_path)
    assert design_main(["run", str(path), "--library", str(library), "--out", str(out)]) == 2
    _one_line_error(capsys, needle)


def test_a_rerun_replaces_the_previous_runs_files_only(tmp_path, capsys, library):
    path = _target(tmp_path, SMALL)
    out = tmp_path / "o"
    assert design_main(["run", str(path), "--library", str(library), "--out", str(out), "--quiet"]) in (0, 1)
    assert design_main(["sensitivity", str(out), "--n-pressure", "3", "--n-duration", "2"]) == 0
    (out / "notes.txt").write_text("mine")
    assert (out / "sensitivity.json").is_file()
    first = json.loads((out / "design.json").read_text())
    assert design_main(["run", str(path), "--library", str(library), "--out", str(out), "--quiet",
                        "--seed", "7"]) in (0, 1)
    assert not (out / "sensitivity.json").exists() and not (out / "sensitivity.png").exists()
    assert (out / "notes.txt").read_text() == "mine"  # not a file of ours: left alone
    second = json.loads((out / "design.json").read_text())
    assert second["optimiser"]["seed"] == 7 and first["optimiser"]["seed"] != 7
    assert sorted(p.name for p in out.iterdir() if p.is_file()) == sorted(
        ["notes.txt", "design.json", *second["files"].values()])
    assert not list(out.rglob(".*.tmp"))


@pytest.mark.parametrize("record, needle", [
    ('{"name": "x", "Z": 1', "cannot be read as JSON"),
    ("[]", "not a design record"),
    ("{}", "not a usable design record"),
])
def test_sensitivity_of_a_broken_record(tmp_path, capsys, library, record, needle):
    (tmp_path / "design.json").write_text(record)
    assert design_main(["sensitivity", str(tmp_path), "--library", str(library)]) == 2
    _one_line_error(capsys, needle)


@pytest.mark.parametrize("args, needle", [
    (["--n-pressure", "1000", "--n-duration", "1000"], "at most 20000 grid points"),
    (["--p-max-kPa", "inf"], "finite and positive"),
])
def test_sensitivity_grid_limits(tmp_path, capsys, args, needle):
    assert design_main(["sensitivity", str(tmp_path), *args]) == 2
    _one_line_error(capsys, needle)


# ------------------------------------------------------------------ network -----
def _system(tmp_path, library, text, name="s"):
    path = tmp_path / f"{name}.toml"
    path.write_text(f'library = "{library}"\n' + text)
    return path


FIG3C = (EXAMPLES / "fig3c.toml").read_text()


@pytest.mark.parametrize("edit, needle", [
    (lambda t: t.replace("pressure_kPa = 60.0", "pressure_kPa = -60.0"), "must be >= 0"),
    (lambda t: t.replace("pressure_kPa = 60.0", "pressure_kPa = 1e300"), "must be at most"),
    (lambda t: t.replace('name = "a2"', 'name = "in"').replace('to = "a2"', 'to = "in"')
     .replace('from = "a2"', 'from = "in"'), "reserved"),
    (lambda t: t.replace("t_max_s = 25.0", "t_max_s = 25.0\nn_out = 100000000000"), "n_out"),
    (lambda t: 'description = 5\n' + t, "description"),
])
def test_bad_system_values(tmp_path, capsys, library, edit, needle):
    path = _system(tmp_path, library, edit(FIG3C))
    assert network_main(["simulate", str(path), "--out", str(tmp_path / "o"), "--method", "fast"]) == 2
    _one_line_error(capsys, needle)
    assert not (tmp_path / "o").exists()


def test_overlapping_pulses_are_reported_in_seconds(tmp_path, capsys, library):
    text = FIG3C.replace("[input]\npressure_kPa = 60.0\nduration_s = 2.5\n",
                         "[[input.pulse]]\nstart_s = 0.0\nduration_s = 2.0\npressure_kPa = 60.0\n"
                         "[[input.pulse]]\nstart_s = 1.0\nduration_s = 1.0\npressure_kPa = 30.0\n")
    assert "[[input.pulse]]" in text
    path = _system(tmp_path, library, text)
    assert network_main(["simulate", str(path), "--out", str(tmp_path / "o"), "--method", "fast"]) == 2
    _one_line_error(capsys, r"starts at 1 s, before pulse 1 ends at 2 s")


def test_a_pulse_after_the_horizon_is_a_warning(tmp_path, capsys, library):
    text = FIG3C.replace("[input]\npressure_kPa = 60.0\nduration_s = 2.5\n",
                         "[[input.pulse]]\nstart_s = 30.0\nduration_s = 1.0\npressure_kPa = 60.0\n")
    path = _system(tmp_path, library, text)
    with pytest.warns(UserWarning, match="after the horizon"):
        assert network_main(["simulate", str(path), "--out", str(tmp_path / "o"), "--method", "fast"]) == 0


def test_xi_tubes_without_radius_and_bad_threshold(tmp_path, capsys, library):
    text = re.sub(r"radius_mm = [0-9.]+\n", "", FIG3C)
    text = re.sub(r"length_cm = [0-9.]+\n", "law = \"xi\"\nxi = 2.0\n", text)
    path = _system(tmp_path, library, text)
    out = tmp_path / "o"
    assert network_main(["simulate", str(path), "--out", str(out), "--method", "fast"]) == 0
    cap = capsys.readouterr()
    assert "max Re = n/a" in cap.out and "warning" not in cap.err, cap.err  # no numpy All-NaN warning
    assert json.loads((out / "response.json").read_text())["tubes"][0]["max_reynolds"] is None
    for bad in ("nan", "inf", "-1"):
        assert network_main(["simulate", str(path), "--out", str(out), "--threshold", bad]) == 2
        _one_line_error(capsys, "--threshold")


def test_out_is_checked_before_simulating(tmp_path, capsys, library, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    path = _system(tmp_path, library, FIG3C)
    assert network_main(["simulate", str(path), "--out", str(blocker)]) == 2
    _one_line_error(capsys, "--out .* exists and is not a folder")
    monkeypatch.chdir(tmp_path)
    assert network_main(["simulate", str(path), "--out", ""]) == 2
    _one_line_error(capsys, "--out must not be empty")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file", "s.toml"]


def test_outputs_follow_the_umask(tmp_path, library):
    import os
    path = _system(tmp_path, library, FIG3C)
    old = os.umask(0o077)
    try:
        assert network_main(["simulate", str(path), "--out", str(tmp_path / "o"), "--method", "fast"]) in (0, 1)
    finally:
        os.umask(old)
    for name in ("response.json", "timeseries.csv", "response.png"):
        assert (tmp_path / "o" / name).stat().st_mode & 0o777 == 0o600


def test_leaving_the_range_names_the_actuator_and_the_time(tmp_path, capsys, library):
    """A 3 mm tube overfills the first actuator at once: the reference integrator stops
    there and says which actuator left which range, and when in seconds."""
    path = _system(tmp_path, library, FIG3C.replace("radius_mm = 0.381", "radius_mm = 3.0"))
    assert network_main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert re.search(r"left the library's dV range at T <= \S+ \(t = \S+ s; actuator a1, valid dV in", err), err


def test_too_wide_a_tube_is_refused(tmp_path, capsys, library):
    path = _system(tmp_path, library, FIG3C.replace("radius_mm = 0.381", "radius_mm = 1000.0"))
    assert network_main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "radius_mm` must be at most 10")


# ------------------------------------------------------------------ library -----
def _broken_library(src, dst, edit):
    dst.write_bytes(Path(src).read_bytes())
    with h5py.File(dst, "r+") as f:
        edit(f)
    return dst


@pytest.mark.parametrize("edit, needle", [
    (lambda f: f["thickness"].write_direct(f["thickness"][()][::-1].copy()), "increasing"),
    (lambda f: (f.__delitem__("grid/K"), f.create_dataset("grid/K", data=np.zeros(5))), "shapes"),
    (lambda f: (f.__delitem__("raw"), f.create_dataset("raw", data=1)), "malformed"),
    (lambda f: f.__delitem__("grid/dV_max"), "missing a dataset"),
])
def test_malformed_libraries_are_one_line(tmp_path, capsys, library, edit, needle):
    bad = _broken_library(library, tmp_path / "bad.h5", edit)
    with pytest.raises(LibraryFormatError, match=needle):
        read_library(bad)
    path = _system(tmp_path, bad, FIG3C)
    assert network_main(["simulate", str(path), "--out", str(tmp_path / "o"), "--method", "fast"]) == 2
    _one_line_error(capsys, needle)


def test_touching_pulses_are_accepted(tmp_path, library):
    """0.1 s + 0.9 s ends at 1.0 s only up to rounding in T = t / 25 s."""
    text = FIG3C.replace("[input]\npressure_kPa = 60.0\nduration_s = 2.5\n",
                         "[[input.pulse]]\nstart_s = 0.1\nduration_s = 0.9\npressure_kPa = 60.0\n"
                         "[[input.pulse]]\nstart_s = 1.0\nduration_s = 1.0\npressure_kPa = 30.0\n")
    path = _system(tmp_path, library, text)
    assert network_main(["simulate", str(path), "--out", str(tmp_path / "o"), "--method", "fast"]) == 0


def test_leaving_the_range_blanks_every_later_sample(tmp_path, capsys, library):
    """Past dV_max nothing is reported: the stop is the first output sample outside the
    range, and every finite sample lies inside it (with the run-away event as before)."""
    text = FIG3C.replace("pressure_kPa = 60.0", "pressure_kPa = 100.0").replace("duration_s = 2.5",
                                                                                "duration_s = 20")
    path = _system(tmp_path, library, text)
    out = tmp_path / "o"
    assert network_main(["simulate", str(path), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    t_stop = float(re.search(r"at T <= (\S+) ", err).group(1))
    rows = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    finite = np.isfinite(rows["dV_a1"]) & np.isfinite(rows["dV_a2"])
    dv_max = read_library(library).interpolator().curves(np.array([4e-3, 4e-3])).dV_max
    assert np.all(rows["dV_a1"][finite] <= dv_max[0]) and np.all(rows["dV_a2"][finite] <= dv_max[1])
    assert rows["T"][~finite][0] == pytest.approx(t_stop, abs=1e-9) and np.all(~finite[rows["T"] >= t_stop])


def test_prepare_out_keeps_what_a_run_did_not_write(tmp_path):
    from design.cli_run import prepare_out

    out = tmp_path / "r"
    out.mkdir()
    (out / "design.json").write_text(json.dumps({"optimiser": {}, "files": {"system": "system.toml",
                                                                            "evil": "../outside.txt"}}))
    for name in ("system.toml", "sensitivity.png", "sensitivity-mine.png", "notes.txt"):
        (out / name).write_text("x")
    (tmp_path / "outside.txt").write_text("x")
    (tmp_path / "elsewhere").mkdir()
    (out / "cma").symlink_to(tmp_path / "elsewhere")
    prepare_out(out)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "sensitivity-mine.png"]
    assert (tmp_path / "outside.txt").is_file() and (tmp_path / "elsewhere").is_dir()
    (out / "design.json").write_text(json.dumps({"files": {"n": "notes.txt"}}))  # not a run's record
    prepare_out(out)
    assert (out / "notes.txt").is_file() and (out / "design.json").is_file()


def test_fig3_table_reads_nulls():
    """response.json writes null for values not computed (a run that stopped at once)."""
    from actuator_fe.library_report import fig3_table

    table = fig3_table({"fig3c": {"rc": 1, "message": "left the range", "actuators": [
        {"name": "a1", "thickness_mm": 4.0, "kappa_max_per_m": None, "K_max": None, "t_at_max_s": None}]}})
    assert "| fig3c | a1 | 4.00 | n/a (n/a) | n/a |" in table and "left the range" in table


def test_no_out_folder_for_a_thickness_outside_the_library(tmp_path, capsys, library):
    path = _system(tmp_path, library, FIG3C.replace("thickness_mm = 4.0", "thickness_mm = 9.0", 1))
    assert network_main(["simulate", str(path), "--out", str(tmp_path / "o" / "deep")]) == 2
    _one_line_error(capsys, r"s\.toml: actuator thickness outside the library's range \[1\.5, 4\] mm: a1 \(9 mm\)")
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(__import__("shutil").which("make") is None, reason="needs make")
@pytest.mark.parametrize("settings, needle", [
    (["PRESET=coarse", "COUNT=2"], "give LIBRARY=FILE"),
    (["MAX_DV=5"], "give LIBRARY=FILE"),
    (["COUNT=22", "LIBRARY=library/actuators-22.h5"], "give FIGURES=DIR"),
])
def test_make_library_refuses_to_overwrite_the_shipped_files_with_another_build(settings, needle):
    """A trial build (another preset, count or solver setting) without LIBRARY= would have
    replaced library/actuators.h5, which every design reads, and another file in library/
    without FIGURES= the shipped figures; make stops before building."""
    import os
    import subprocess

    repo = Path(__file__).resolve().parent.parent
    before = (repo / "library" / "actuators.h5").stat().st_mtime_ns
    # make's variables of the calling environment (make test LIBRARY=..., MAKEFLAGS) stay out
    guarded = {"LIBRARY", "FIGURES", "MAKEFLAGS", "MFLAGS", "MAKELEVEL", "PRESET", "THICKNESSES", "COUNT",
               "MAX_DV", "GENT_STOP", "RESCUE_GENT", "INERTIA", "SNAP", "RETRY", "PRECISION", "REPRODUCIBLE"}
    env = {k: v for k, v in os.environ.items() if k not in guarded}
    # PY=false: should the guard fail, the build command fails at once instead of building
    out = subprocess.run(["make", "-s", "-o", ".venv/.installed", "PY=false", "library", *settings], cwd=repo,
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert needle in out.stderr and "overwrite the shipped" in out.stderr
    assert (repo / "library" / "actuators.h5").stat().st_mtime_ns == before


def test_a_bug_is_exit_3_with_its_traceback(monkeypatch, capsys):
    """An unexpected exception is neither a numerical stop (1) nor bad input (2)."""
    import design.cli_run

    def broken(args):
        raise RuntimeError("something the code did not expect")

    monkeypatch.setattr(design.cli_run, "run", broken)
    assert design_main(["run", "fig5a"]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err and "RuntimeError: something the code did not expect" in err
    assert err.strip().splitlines()[-1].startswith("python -m design run: internal error (RuntimeError")


def test_a_damaged_library_is_one_line_not_a_traceback(tmp_path, capsys, library):
    """A compressed chunk that no longer decodes: h5py raises OSError on reading, which
    the reader turns into a LibraryFormatError (exit 2), not an internal error (exit 3)."""
    from test_library_format import damage_a_chunk  # tests/ is on sys.path (pytest's rootdir import)

    damaged = tmp_path / "damaged.h5"
    damaged.write_bytes(Path(library).read_bytes())
    damage_a_chunk(damaged)
    path = _system(tmp_path, library, FIG3C)
    assert network_main(["simulate", str(path), "--library", str(damaged), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "the file is damaged")
    assert design_main(["run", "fig5a", "--library", str(damaged), "--out", str(tmp_path / "d")]) == 2
    _one_line_error(capsys, "the file is damaged")


def test_a_folder_given_as_the_library_is_named_as_one(tmp_path, capsys, library):
    """The library reader says it (one place), whichever command was given the folder."""
    folder = tmp_path / "lib.h5"
    folder.mkdir()
    path = _system(tmp_path, library, FIG3C)
    assert network_main(["simulate", str(path), "--library", str(folder), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "lib.h5 is a folder, not a library file")
    assert design_main(["run", "fig5a", "--library", str(folder), "--out", str(tmp_path / "d")]) == 2
    _one_line_error(capsys, "lib.h5 is a folder, not a library file")


# ------------------------------------------------ the thirtieth session's review -----
def test_a_system_file_that_is_not_utf8_is_one_line(tmp_path, capsys, library):
    """A BOM-less UTF-16 start or one Latin-1 byte in a comment was a UnicodeDecodeError
    traceback (exit 3)."""
    for name, head in (("bom", b"\xff\xfe"), ("latin1", "# caf\xe9\n".encode("latin-1"))):
        path = tmp_path / f"{name}.toml"
        path.write_bytes(head + _system(tmp_path, library, FIG3C).read_bytes())
        assert network_main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2
        _one_line_error(capsys, rf"{name}.toml: not a UTF-8 text file")
    assert not (tmp_path / "o").exists()


def test_a_folder_named_as_the_system_files_library_is_named_as_one(tmp_path, capsys):
    """It said "the system file names none and the default ... does not exist"."""
    path = tmp_path / "s.toml"
    path.write_text(f'library = "{tmp_path}"\n' + FIG3C)
    assert network_main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, r"s.toml: `library` .* is a folder, not a library file")


@pytest.fixture(scope="module")
def design_folder(tmp_path_factory, library):
    folder = tmp_path_factory.mktemp("design")
    path = _target(folder, SMALL)
    assert design_main(["run", str(path), "--library", str(library), "--out", str(folder / "o"),
                        "--quiet"]) in (0, 1)
    return folder / "o"


@pytest.mark.parametrize("edit, needle", [
    (lambda r: r.update(t_input_s=float("inf")), r"`t_input_s` must be a finite number, got inf"),
    (lambda r: r.update(p_input_kPa=-50), r"`p_input_kPa` must be >= 0, got -50"),
    (lambda r: r.update(p_input_kPa=float("nan")), r"`p_input_kPa` must be a finite number"),
    (lambda r: r["tubes"][1].update(length_cm=-1.0), r"`tubes\[1\].length_cm` must be > 0, got -1.0"),
    (lambda r: r["tubes"][0].update(length_cm=None), r"`tubes\[0\].length_cm` must be a finite number, got None"),
    (lambda r: r.update(tubes=[]), r"`tubes` must not be empty"),
    (lambda r: r.update(tubes="x"), r"`tubes` must be a list, got str"),
    (lambda r: r.update(actuators=None), r"`actuators` must be a list, got NoneType"),
    (lambda r: r.update(thickness_mm=[4.0]), r"`thickness_mm` must have 2 entries"),
    (lambda r: r.update(schema="other"), r"`schema` must be 'viscous-sequencing-design'"),
    (lambda r: r.update(schema_version="9.0"), r"`schema_version` must be 1.x, got '9.0'"),
    (lambda r: r["tubes"][1].update(to="a1"), r"`tubes` must lead one tube into each of a1, a2"),
])
def test_sensitivity_names_the_field_of_a_damaged_record(tmp_path, capsys, design_folder, edit, needle):
    """An infinite pulse was a matplotlib traceback (exit 3); a negative pressure or a NaN
    was mapped; a null length gave "unsupported operand type(s)"."""
    rec = json.loads((design_folder / "design.json").read_text())
    edit(rec)
    (tmp_path / "design.json").write_text(json.dumps(rec))
    assert design_main(["sensitivity", str(tmp_path), "--n-pressure", "3", "--n-duration", "2"]) == 2
    err = _one_line_error(capsys, needle)
    assert "design.json is not a usable design record" in err
    assert not list(tmp_path.glob("sensitivity*"))


def test_sensitivity_of_an_intact_record_still_maps(tmp_path, capsys, design_folder):
    (tmp_path / "design.json").write_text((design_folder / "design.json").read_text())
    assert design_main(["sensitivity", str(tmp_path), "--n-pressure", "3", "--n-duration", "2"]) == 0
    assert (tmp_path / "sensitivity.json").is_file()


def test_sensitivity_with_a_folder_as_the_library_is_one_line(tmp_path, capsys, design_folder):
    """It was an IsADirectoryError traceback from the checksum (exit 3)."""
    assert design_main(["sensitivity", str(design_folder), "--library", str(tmp_path)]) == 2
    _one_line_error(capsys, "is a folder, not a library file")


def test_a_target_name_too_long_for_a_folder_is_named(tmp_path, capsys, library, monkeypatch):
    """It blamed --out (never given) and left an empty results/ folder."""
    monkeypatch.chdir(tmp_path)
    path = _target(tmp_path, f'name = "{"a" * 300}"\n' + SMALL)
    assert design_main(["run", str(path), "--library", str(library)]) == 2
    _one_line_error(capsys, r"name must be at most 100 characters .*got 300")
    assert not (tmp_path / "results").exists()
