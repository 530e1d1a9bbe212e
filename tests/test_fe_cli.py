"""`python -m actuator_fe inflate`: bad arguments give one line and exit 2; a short
run on the committed coarse mesh writes the curves with units, the figure and the
ParaView series."""

import csv
import json

import pytest

from actuator_fe.__main__ import main


@pytest.mark.parametrize("argv, needle", [
    (["--thickness", "5", "--mesh", "coarse"], "--thickness must be in [1.5, 4.0] mm"),
    (["--thickness", "1.0", "--mesh", "coarse"], "--thickness must be in [1.5, 4.0] mm"),
    (["--thickness", "2.0", "--mesh", "bogus"], "--mesh must be one of"),
    (["--thickness", "2.0", "--mesh", "coarse", "--max-dv", "-1"], "--max-dv must be > 0"),
    (["--thickness", "2.0", "--mesh", "coarse", "--threads", "-1"], "--threads must be >= 0"),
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
