"""`bench/compare_libraries.py`, the comparison behind library/README.md's statement that
the rebuilt edges library reaches the same states as the one it replaced."""

import dataclasses

import numpy as np
import pytest

from actuator_fe.constants import KAPPA_REF_PER_M, V0_M3
from actuator_fe.library import synthetic_curves, write_library, write_synthetic_library
from fe_helpers import load_bench_script


@pytest.fixture(scope="module")
def compare():
    return load_bench_script("compare_libraries")


def test_changes_are_measured_where_both_curves_go(tmp_path, compare, capsys):
    t = np.linspace(1.5e-3, 4e-3, 3)
    a = write_synthetic_library(tmp_path / "a.h5", t)
    curves = synthetic_curves(t)
    shorter = [dataclasses.replace(c, volume_change_m3=c.volume_change_m3[:150], pressure_Pa=1.01 * c.pressure_Pa[:150],
                                   curvature_per_m=c.curvature_per_m[:150] + 0.002 * KAPPA_REF_PER_M,
                                   converged=c.converged[:150]) for c in curves]
    b = write_library(tmp_path / "b.h5", shorter, provenance={"source": "synthetic"})
    same = compare.compare(a, a)
    assert all(r["dP_rel"] == 0 and r["dK"] == 0 for r in same)
    rows = compare.compare(a, b)
    for r, c in zip(rows, shorter):
        assert r["end_b"] == pytest.approx(c.volume_change_m3[-1] / V0_M3) and r["end_b"] < r["end_a"]
        assert r["common"] == r["end_b"]
        assert r["dP_rel"] == pytest.approx(0.01, rel=1e-9) and r["dK"] == pytest.approx(0.002, rel=1e-6)
    assert compare.main([str(a), str(b)]) == 0 and "| 1.500 |" in capsys.readouterr().out


def test_different_thicknesses_are_refused(tmp_path, compare, capsys):
    a = write_synthetic_library(tmp_path / "a.h5", np.linspace(1.5e-3, 4e-3, 3))
    b = write_synthetic_library(tmp_path / "b.h5", np.linspace(1.5e-3, 4e-3, 4))
    assert compare.main([str(a), str(b)]) == 2
    assert "different thicknesses" in capsys.readouterr().err
