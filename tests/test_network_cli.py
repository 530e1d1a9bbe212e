"""`python -m network simulate` on the Fig. 3 examples and its input errors (exit 2)."""

import json
from pathlib import Path

import numpy as np
import pytest

from actuator_fe.library import file_sha256
from network.__main__ import main
from network.testing import stiff_plateau_curves, write_test_library

EXAMPLES = Path(__file__).resolve().parent.parent / "network" / "examples"


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return write_test_library(tmp_path_factory.mktemp("lib") / "synthetic.h5", stiff_plateau_curves())


def _with_library(tmp_path, name, library, text=None):
    """Copy an example into tmp_path with a `library` line pointing at the test library."""
    text = text if text is not None else (EXAMPLES / f"{name}.toml").read_text()
    path = tmp_path / f"{name}.toml"
    path.write_text(f'library = "{library}"\n' + text)
    return path


@pytest.mark.parametrize("name", ["fig3c", "fig3d", "fig3e"])
def test_cli_on_fig3_examples(tmp_path, library, name, capsys):
    system = _with_library(tmp_path, name, library)
    out = tmp_path / "out"
    assert main(["simulate", str(system), "--out", str(out), "--threshold", "0.05",
                 "--rtol", "1e-6"]) == 0
    result = json.loads((out / "response.json").read_text())
    assert result["ok"] and result["name"] == name
    assert result["library"]["sha256"] == file_sha256(library)
    assert Path(result["library"]["path"]) == Path(library).resolve()
    assert result["inputs"]["input"] == {"pressure_kPa": 60.0, "duration_s": 2.5}
    assert [a["name"] for a in result["actuators"]] == ["a1", "a2"]
    for tube in result["tubes"]:
        assert {"max_reynolds", "laminar", "eps_xi", "max_flow_mL_per_s"} <= tube.keys()
        assert tube["laminar"] == (tube["max_reynolds"] <= 2300)
    assert result["input_schedule"][0]["pressure_kPa"] == pytest.approx(60.0)
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert {"t_s", "p_in_kPa", "kappa_a1_per_m", "p_a2_kPa", "q_t1_mL_per_s", "Re_t2"} <= set(header)
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert data.shape == (1001, len(header))
    assert (out / "response.png").stat().st_size > 10_000
    assert "kappa_max" in capsys.readouterr().out


def test_cli_fig3_trends(tmp_path, library):
    """Qualitative Fig. 3 trends: (c) together, (d) actuator 2 later and less."""
    summary, rise = {}, {}
    for name in ("fig3c", "fig3d"):
        out = tmp_path / name
        assert main(["simulate", str(_with_library(tmp_path, name, library)), "--out", str(out),
                     "--rtol", "1e-6"]) == 0
        summary[name] = json.loads((out / "response.json").read_text())["actuators"]
        data = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
        rise[name] = [data["t_s"][np.argmax(data[f"K_{a}"] >= 0.5 * data[f"K_{a}"].max())]
                      for a in ("a1", "a2")]                  # time to half the maximum
    c1, c2 = summary["fig3c"]
    d1, d2 = summary["fig3d"]
    assert abs(c1["K_max"] - c2["K_max"]) < 0.02 and abs(rise["fig3c"][0] - rise["fig3c"][1]) < 0.1
    assert d2["K_max"] < d1["K_max"] and rise["fig3d"][1] > rise["fig3d"][0] + 0.05


def test_cli_fast_method_and_library_option(tmp_path, library):
    out = tmp_path / "fast"
    assert main(["simulate", str(EXAMPLES / "fig3e.toml"), "--out", str(out),
                 "--library", str(library), "--method", "fast"]) == 0
    ref = tmp_path / "ref"
    assert main(["simulate", str(EXAMPLES / "fig3e.toml"), "--out", str(ref),
                 "--library", str(library)]) == 0
    a = json.loads((out / "response.json").read_text())["actuators"]
    b = json.loads((ref / "response.json").read_text())["actuators"]
    for x, y in zip(a, b):
        assert abs(x["K_max"] - y["K_max"]) < 1e-3


def test_library_relative_to_system_file(tmp_path, library, monkeypatch):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "lib.h5").write_bytes(Path(library).read_bytes())
    system = tmp_path / "sub" / "s.toml"
    system.write_text('library = "lib.h5"\n' + (EXAMPLES / "fig3c.toml").read_text())
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", str(system), "--out", str(tmp_path / "o"), "--method", "fast"]) == 0



def test_library_option_overrides_a_missing_file_library(tmp_path, library):
    """--library wins over the file's own `library`, even one that does not exist."""
    system = tmp_path / "s.toml"
    system.write_text('library = "no-such-library.h5"\n' + (EXAMPLES / "fig3c.toml").read_text())
    assert main(["simulate", str(system), "--out", str(tmp_path / "o"), "--method", "fast"]) == 2
    out = tmp_path / "o2"
    assert main(["simulate", str(system), "--out", str(out), "--method", "fast",
                 "--library", str(library)]) == 0
    assert json.loads((out / "response.json").read_text())["library"]["sha256"] == file_sha256(library)


def test_model_table_is_optional(tmp_path, library):
    """Every [model] key has a default, so the table may be left out: the same response."""
    text = (EXAMPLES / "fig3c.toml").read_text()
    start = text.index("[model]")
    end = text.index("[[", start)
    assert "t_max_s" in text[start:end]
    runs = {}
    for tag, body in (("with", text), ("without", text[:start] + text[end:])):
        path = _with_library(tmp_path, f"fig3c-{tag}", library, body)
        assert main(["simulate", str(path), "--out", str(tmp_path / tag), "--method", "fast"]) == 0
        runs[tag] = json.loads((tmp_path / tag / "response.json").read_text())["actuators"]
    assert [a["K_max"] for a in runs["with"]] == [a["K_max"] for a in runs["without"]]

def test_multi_pulse_input(tmp_path, library):
    text = (EXAMPLES / "fig3d.toml").read_text().replace(
        "[input]\npressure_kPa = 60.0\nduration_s = 2.5\n",
        "[[input.pulse]]\npressure_kPa = 60.0\nduration_s = 1.0\n"
        "[[input.pulse]]\nstart_s = 5.0\npressure_kPa = 40.0\nduration_s = 1.5\n")
    out = tmp_path / "o"
    assert main(["simulate", str(_with_library(tmp_path, "multi", library, text)), "--out", str(out),
                 "--method", "fast"]) == 0
    pieces = json.loads((out / "response.json").read_text())["input_schedule"]
    assert [round(p["pressure_kPa"], 6) for p in pieces] == [60.0, 0.0, 40.0, 0.0]
    assert [p["start_s"] for p in pieces] == pytest.approx([0.0, 1.0, 5.0, 6.5])


BASE = (EXAMPLES / "fig3c.toml").read_text()


@pytest.mark.parametrize("edit, message", [
    (lambda s: s + "\n[[[broken", "malformed TOML"),
    (lambda s: s.replace("t_max_s = 25.0", "t_max_s = 25.0\ncolour = 1"), "unknown key(s) ['colour']"),
    (lambda s: s.replace('to = "a2"', 'to = "a9"'), "unknown node 'a9'"),
    (lambda s: s.replace("length_cm = 10.0", "length_cm = -1.0", 1), "`length_cm` must be > 0"),
    (lambda s: s.replace("radius_mm = 0.381", "radius_mm = 0"), "`radius_mm` must be > 0"),
    (lambda s: s.replace("duration_s = 2.5", "duration_s = 0.0"), "`duration_s` must be > 0"),
    (lambda s: s.replace("thickness_mm = 4.0", "thickness_mm = 1.0", 1), "outside the library"),
    (lambda s: s + '\n[[actuator]]\nname = "a3"\nthickness_mm = 3.0\n', "'a3' not connected to the source"),
    (lambda s: s.replace('tube_law = "minor-loss"', 'tube_law = "laminar"'), "`tube_law` must be one of"),
    (lambda s: s.replace("[input]", "[inputs]"), "unknown key(s) ['inputs']"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, library, capsys, edit, message):
    system = _with_library(tmp_path, "bad", library, edit(BASE))
    assert main(["simulate", str(system), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


def test_missing_and_foreign_library_exit_2(tmp_path, capsys):
    system = _with_library(tmp_path, "nolib", tmp_path / "nope.h5", BASE)
    assert main(["simulate", str(system), "--out", str(tmp_path / "o")]) == 2
    assert "not found" in capsys.readouterr().err
    foreign = tmp_path / "foreign.h5"
    import h5py
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    system = _with_library(tmp_path, "foreign", foreign, BASE)
    assert main(["simulate", str(system), "--out", str(tmp_path / "o")]) == 2
    assert "not an actuator library" in capsys.readouterr().err
    text = tmp_path / "text.h5"
    text.write_text("hello")
    system = _with_library(tmp_path, "text", text, BASE)
    assert main(["simulate", str(system), "--out", str(tmp_path / "o")]) == 2
    assert "not an HDF5 file" in capsys.readouterr().err
    assert main(["simulate", str(tmp_path / "absent.toml"), "--out", str(tmp_path / "o")]) == 2


def test_default_out_folder_is_named_after_the_system(tmp_path, library, monkeypatch):
    """Without --out the results go to out/<the system's name> (two designs' system.toml
    files no longer share out/system/)."""
    from network.cli_simulate import default_out

    monkeypatch.chdir(tmp_path)
    for name in ("fig3c", "fig3d"):
        folder = tmp_path / name
        folder.mkdir()
        system = _with_library(folder, name, library)
        renamed = folder / "system.toml"
        system.rename(renamed)
        assert main(["simulate", str(renamed), "--rtol", "1e-6"]) == 0
    for name in ("fig3c", "fig3d"):
        assert json.loads((tmp_path / "out" / name / "response.json").read_text())["name"] == name
    assert default_out("my system/v2", "x/system.toml") == Path("out") / "my_system_v2"
    assert default_out("..", "x/system.toml") == Path("out") / "system"
