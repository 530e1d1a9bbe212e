"""The library file format: writer/reader round trip, schema checks, interpolation."""

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from actuator_fe.constants import G_PA, KAPPA_REF_PER_M, V0_M3
from actuator_fe.interpolation import NEGATIVE_DV_TOLERANCE, LibraryRangeError
from actuator_fe.library import (
    SCHEMA_VERSION, LibraryFormatError, RawCurve, read_library, synthetic_curves,
    write_library, write_synthetic_library)


def _linear_in_t_curves(ts, n=60):
    """P and K affine in t at every dV, so linear blending in t must be exact."""
    out = []
    for t in ts:
        dV = np.linspace(0, 2.0, n)
        s = t / 1e-3
        P = (0.5 + 0.2 * s) * np.tanh(dV / 0.1) + 0.05 * s * dV
        K = (1.2 - 0.1 * s) * dV
        out.append(RawCurve(thickness_m=t, volume_change_m3=dV * V0_M3, pressure_Pa=P * G_PA,
                            curvature_per_m=K * KAPPA_REF_PER_M, converged=np.ones(n, bool)))
    return out


@pytest.mark.parametrize("n_t", [1, 2, 5])
@pytest.mark.parametrize("n_grid", [11, 301])
def test_round_trip(tmp_path, n_t, n_grid):
    ts = np.linspace(1.5e-3, 4e-3, n_t)
    curves = synthetic_curves(ts, n_points=37)
    prov = {"mesh": {"preset": "coarse", "n_dofs": 1234}, "solver": {"rtol": 1e-8},
            "geometry": {"length_m": 0.075}, "materials": {"ecoflex": {"G_Pa": 19430.0}}}
    path = write_library(tmp_path / "lib.h5", curves, provenance=prov, n_grid=n_grid)
    lib = read_library(path)
    assert lib.dV.size == n_grid and lib.P.shape == (n_t, n_grid)
    np.testing.assert_array_equal(lib.thickness_m, ts)
    for a, b in zip(curves, lib.raw):
        np.testing.assert_array_equal(a.volume_change_m3, b.volume_change_m3)
        np.testing.assert_array_equal(a.pressure_Pa, b.pressure_Pa)
        np.testing.assert_array_equal(a.curvature_per_m, b.curvature_per_m)
        np.testing.assert_array_equal(a.converged, b.converged)
        assert a.stop_reason == b.stop_reason and a.meta == b.meta
    assert lib.attrs["mesh"] == prov["mesh"] and lib.attrs["solver"] == prov["solver"]
    assert lib.attrs["schema_version"] == SCHEMA_VERSION
    assert lib.v0_m3 == V0_M3 and lib.G_Pa == G_PA and lib.kappa_ref_per_m == KAPPA_REF_PER_M
    for key in ("package_version", "git_commit", "created"):
        assert lib.attrs[key]
    assert "T" in lib.attrs["created"] and lib.attrs["created"].endswith("+00:00")
    assert len(lib.checksum()) == 64
    # Units everywhere, dimension scales attached.
    with h5py.File(path) as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                assert "units" in obj.attrs, name
        f.visititems(visit)
        assert f["grid/P"].dims[0][0] == f["thickness"]
        assert f["grid/K"].dims[1][0] == f["grid/dV"]


def test_no_temporary_left_and_atomic_failure(tmp_path):
    path = write_synthetic_library(tmp_path / "lib.h5")
    before = path.read_bytes()
    bad = synthetic_curves([2e-3])
    bad = [RawCurve(thickness_m=2e-3, volume_change_m3=bad[0].volume_change_m3[:2],
                    pressure_Pa=bad[0].pressure_Pa[:2], curvature_per_m=bad[0].curvature_per_m[:2],
                    converged=np.ones(2, bool))]
    with pytest.raises(LibraryFormatError):
        write_library(path, bad)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib.h5"]


def test_schema_errors(tmp_path):
    path = write_synthetic_library(tmp_path / "lib.h5")
    with h5py.File(path, "a") as f:
        f.attrs["schema_version"] = "2.0"
    with pytest.raises(LibraryFormatError, match="schema version 2.0"):
        read_library(path)
    with h5py.File(path, "a") as f:
        f.attrs["schema_version"] = "1.7"  # a newer minor version is readable
    read_library(path)
    with h5py.File(path, "a") as f:
        f.attrs["schema"] = "something-else"
    with pytest.raises(LibraryFormatError, match="not an actuator library"):
        read_library(path)
    (tmp_path / "junk.h5").write_text("not hdf5")
    with pytest.raises(LibraryFormatError, match="not an HDF5 file"):
        read_library(tmp_path / "junk.h5")
    with pytest.raises(LibraryFormatError, match="not found"):
        read_library(tmp_path / "missing.h5")


def test_linear_in_thickness_and_exact_at_nodes(tmp_path):
    ts = np.array([1.5e-3, 2.5e-3, 4e-3])
    lib = read_library(write_library(tmp_path / "l.h5", _linear_in_t_curves(ts), n_grid=401))
    it = lib.interpolator()
    dV = np.linspace(0, 1.9, 57)
    # At library thicknesses the grid interpolant reproduces the raw PCHIP closely.
    for c in lib.raw:
        cs = it.curves(np.full(dV.size, c.thickness_m))
        ref = PchipInterpolator(c.volume_change_m3 / V0_M3, c.pressure_Pa / G_PA)(dV)
        np.testing.assert_allclose(cs.pressure(dV), ref, atol=2e-3)
    # Between thicknesses the blend is linear in t: the midpoint is the mean of neighbours.
    t_mid = 0.5 * (ts[0] + ts[1])
    mid = it.curves(np.full(dV.size, t_mid))
    a, b = it.curves(np.full(dV.size, ts[0])), it.curves(np.full(dV.size, ts[1]))
    np.testing.assert_allclose(mid.pressure(dV), 0.5 * (a.pressure(dV) + b.pressure(dV)), rtol=1e-12)
    np.testing.assert_allclose(mid.curvature(dV), 0.5 * (a.curvature(dV) + b.curvature(dV)), rtol=1e-12)
    # Since the data are affine in t, the blend matches the formula at any t.
    s = t_mid / 1e-3
    np.testing.assert_allclose(mid.curvature(dV), (1.2 - 0.1 * s) * dV, atol=1e-9)


def test_shape_preserving_and_slope(tmp_path):
    lib = read_library(write_synthetic_library(tmp_path / "l.h5", n_grid=201))
    cs = lib.interpolator().curves(np.array([2.2e-3]))
    dV = np.linspace(0, cs.dV_max[0], 4001)[:, None]
    K = cs.curvature(dV)[:, 0]
    assert np.all(np.diff(K) >= -1e-14), "monotone data must give a monotone interpolant"
    h = 1e-6
    x = np.linspace(0.01, cs.dV_max[0] - 0.01, 50)[:, None]
    fd = (cs.pressure(x + h) - cs.pressure(x - h)) / (2 * h)
    np.testing.assert_allclose(cs.pressure_slope(x), fd, rtol=1e-4, atol=1e-5)


def test_vectorised_over_actuators(tmp_path):
    lib = read_library(write_synthetic_library(tmp_path / "l.h5"))
    it = lib.interpolator()
    t = np.array([[4.0, 2.9, 2.1, 1.5]] * 3) * 1e-3
    cs = it.curves(t)
    dV = np.random.default_rng(0).uniform(0, 1.5, size=(7, 3, 4))
    P = cs.pressure(dV)
    assert P.shape == (7, 3, 4)
    one = it.curves(np.array([t[1, 2]])).pressure(dV[4, 1, 2][None])
    np.testing.assert_allclose(P[4, 1, 2], one[0], rtol=1e-14)


def test_range_errors(tmp_path):
    lib = read_library(write_synthetic_library(tmp_path / "l.h5", thicknesses_m=[2e-3, 3e-3]))
    it = lib.interpolator()
    with pytest.raises(LibraryRangeError, match="thickness 1.5 mm"):
        it.curves(np.array([1.5e-3]))
    cs = it.curves(np.array([2.5e-3]))
    # Between two rows the valid range is the smaller of the two.
    assert cs.dV_max[0] == pytest.approx(min(lib.dV_max))
    with pytest.raises(LibraryRangeError, match="outside the library's valid volume range"):
        cs.pressure(np.array([cs.dV_max[0] + 1e-3]))
    with pytest.raises(LibraryRangeError):
        cs.curvature(np.array([-2 * NEGATIVE_DV_TOLERANCE]))
    # Non-strict evaluation clamps and the mask says so.
    x = np.array([cs.dV_max[0] + 0.5])
    assert not cs.in_range(x)[0]
    assert cs.pressure(x, strict=False)[0] == pytest.approx(cs.pressure(cs.dV_max)[0])
    # Slightly below zero: linear continuation with the slope at zero.
    small = -0.5 * NEGATIVE_DV_TOLERANCE
    assert cs.pressure(np.array([small]))[0] == pytest.approx(small * cs.P_slopes[0, 0])


def test_reader_does_not_import_fe_packages():
    code = ("import sys, actuator_fe.library, actuator_fe.interpolation; "
            "bad = [m for m in ('gmsh', 'skfem', 'meshio') if m in sys.modules]; "
            "sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_valid_points_increase_strictly():
    """A curve that turns back in dv (an unconverged excursion) keeps only the points
    beyond every earlier one: PCHIP needs strictly increasing abscissae."""
    dv = np.array([0.0, 1.0, 2.0, 1.0, 2.0, 3.0]) * 1e-7
    c = RawCurve(thickness_m=2e-3, volume_change_m3=dv, pressure_Pa=np.arange(6.0),
                 curvature_per_m=np.arange(6.0), converged=np.ones(6, bool))
    x, p, _ = c.valid_points()
    np.testing.assert_array_equal(x, dv[[0, 1, 2, 5]])
    np.testing.assert_array_equal(p, [0.0, 1.0, 2.0, 5.0])


def _copy(src, dst):
    dst.write_bytes(src.read_bytes())
    return dst


def damage_a_chunk(path, dataset: str = "grid/P") -> None:
    """Flip ten bytes inside the first compressed chunk of ``dataset``: h5py then fails
    to decode it (OSError on reading)."""
    with h5py.File(path, "r") as f:
        chunk = f[dataset].id.get_chunk_info(0)
    data = bytearray(Path(path).read_bytes())
    for i in range(chunk.byte_offset + 50, chunk.byte_offset + 60):
        data[i] ^= 0xFF
    Path(path).write_bytes(bytes(data))


def test_damaged_or_foreign_files_are_refused(tmp_path):
    """What the reader refuses, naming the file: other normalisation constants (the
    network reads with the package's), a missing schema version, a grid that is not the
    resampling of the raw curves, a chunk that does not decode, a folder."""
    good = write_synthetic_library(tmp_path / "lib.h5")
    read_library(good)
    cases = {
        "G_Pa = 38860 differs from the package's 19430": lambda f: f.attrs.__setitem__("G_Pa", 2 * G_PA),
        "missing the attribute v0_m3": lambda f: f.attrs.__delitem__("v0_m3"),
        "no schema_version attribute": lambda f: f.attrs.__delitem__("schema_version"),
        r"grid/P is not the resampling of the raw curves": lambda f: f["raw"][sorted(f["raw"])[1]]["pressure"]
        .__setitem__(5, 1.5 * f["raw"][sorted(f["raw"])[1]]["pressure"][5]),
    }
    for k, (needle, edit) in enumerate(cases.items()):
        path = _copy(good, tmp_path / f"case{k}.h5")
        with h5py.File(path, "a") as f:
            edit(f)
        with pytest.raises(LibraryFormatError, match=needle) as info:
            read_library(path)
        assert str(path) in str(info.value)
    path = _copy(good, tmp_path / "flipped.h5")
    damage_a_chunk(path)
    with pytest.raises(LibraryFormatError, match="the file is damaged"):
        read_library(path)
    (tmp_path / "dir.h5").mkdir()
    with pytest.raises(LibraryFormatError, match="is a folder"):
        read_library(tmp_path / "dir.h5")
