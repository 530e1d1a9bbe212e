"""The actuator library file: the contract between the FE stage and the rest.

This is the one module that opens the library's HDF5 file. It imports h5py and numpy
only (never gmsh or scikit-fem), so the network and design stages can read a library
without the FE dependencies. The schema is documented in ``docs/library-format.md``.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import re
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .atomic import atomic_output
from .constants import G_PA, KAPPA_REF_PER_M, THICKNESS_MAX_M, THICKNESS_MIN_M, V0_M3
from .interpolation import ActuatorInterpolator, curve_at

SCHEMA_NAME = "pneunet-actuator-library"
SCHEMA_VERSION = "1.0"
#: Default number of nodes of the regular dV grid.
DEFAULT_GRID_POINTS = 1201


class LibraryFormatError(ValueError):
    """The file is missing, not a library, or of an unsupported schema version."""


def default_library_path() -> Path:
    """The library that ships with the repository: ``library/actuators.h5``."""
    return Path(__file__).resolve().parent.parent / "library" / "actuators.h5"


def file_sha256(path) -> str:
    """SHA-256 hex digest of a file (recorded with every result that used it)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True, kw_only=True)
class RawCurve:
    """One FE inflation curve, SI units.

    Attributes
    ----------
    thickness_m : float
        Top-layer thickness t [m].
    volume_change_m3, pressure_Pa, curvature_per_m : ndarray, shape (n,)
        Cavity volume change dv [m^3], gauge pressure p [Pa], bending curvature kappa
        [1/m] along the inflation, starting at the undeformed state (0, 0, 0).
    converged : ndarray of bool, shape (n,)
        Whether each point's Newton solve converged; unconverged points are kept in the
        raw data but not used for the grid.
    stop_reason : str
        Why the inflation ended: one of `actuator_fe.solver.StopReason`'s strings
        (``curvature_reached``, ``gent_limit``, ...); free text for synthetic curves.
    meta : dict
        Per-curve extras (steps, wall time, mesh size); JSON-serialisable.
    """

    thickness_m: float
    volume_change_m3: np.ndarray
    pressure_Pa: np.ndarray
    curvature_per_m: np.ndarray
    converged: np.ndarray
    stop_reason: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        arrays = {}
        for name in ("volume_change_m3", "pressure_Pa", "curvature_per_m"):
            arrays[name] = np.asarray(getattr(self, name), dtype=float)
        conv = np.asarray(self.converged, dtype=bool)
        n = arrays["volume_change_m3"].shape
        if len(n) != 1 or any(a.shape != n for a in arrays.values()) or conv.shape != n:
            raise LibraryFormatError("raw curve arrays must be 1-D and of equal length")
        if not THICKNESS_MIN_M - 1e-12 <= self.thickness_m <= THICKNESS_MAX_M + 1e-12:
            raise LibraryFormatError(
                f"thickness {self.thickness_m * 1e3:g} mm outside [1.5, 4.0] mm")
        for name, a in arrays.items():
            object.__setattr__(self, name, a)
        object.__setattr__(self, "converged", conv)

    def valid_points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The converged prefix with strictly increasing volume: (dv, p, kappa)."""
        ok = self.converged & np.isfinite(self.pressure_Pa) & np.isfinite(self.curvature_per_m)
        n = ok.size if ok.all() else int(np.argmin(ok))
        dv, p, k = (a[:n] for a in (self.volume_change_m3, self.pressure_Pa, self.curvature_per_m))
        # a point is kept when its dv is above every earlier point's: strictly increasing
        keep = np.r_[True, dv[1:] > np.maximum.accumulate(dv)[:-1]] if n else np.zeros(0, bool)
        return dv[keep], p[keep], k[keep]

    def plateau_pressure_Pa(self) -> float:
        """Pressure at the first local maximum of p(dv) (the plateau's onset); NaN if none."""
        _, p, _ = self.valid_points()
        inner = np.nonzero((p[1:-1] >= p[:-2]) & (p[1:-1] > p[2:]))[0]
        return float(p[inner[0] + 1]) if inner.size else float("nan")


def describe_stop(stop_reason: str, message: str) -> str:
    """A curve's stop reason for a reader. ``gent_limit`` covers both the solver's
    deliberate Gent check and a Newton failure near the lock; the solver's message tells
    them apart and gives the largest (I1bar-3)/Jm reached, which is added."""
    m = re.search(r"\(I1bar-3\)/Jm = ([0-9.]+)", message)
    if stop_reason != "gent_limit" or m is None:
        return stop_reason
    kind = "Newton failed near the lock" if message.startswith("Newton failed") else "Gent check"
    return f"gent_limit ({kind}, {m.group(1)})"


@dataclass(frozen=True, kw_only=True)
class ActuatorLibrary:
    """An actuator library as read from (or about to be written to) a file.

    Attributes
    ----------
    thickness_m : ndarray, shape (n_t,)
    dV : ndarray, shape (n_v,)
        Regular normalised volume grid dV = dv / v0.
    P, K : ndarray, shape (n_t, n_v)
        Normalised pressure p/G and curvature kappa/kappa_ref; NaN beyond each row's
        valid range.
    dV_max : ndarray, shape (n_t,)
        Last valid grid volume of each thickness.
    raw : tuple of RawCurve
    attrs : dict
        File attributes: normalisation constants, provenance, parameters.
    path : Path or None
    """

    thickness_m: np.ndarray
    dV: np.ndarray
    P: np.ndarray
    K: np.ndarray
    dV_max: np.ndarray
    raw: tuple[RawCurve, ...]
    attrs: dict[str, Any]
    path: Path | None = None

    def interpolator(self) -> ActuatorInterpolator:
        """The library's interpolator, built once (`read_library` builds it to check the
        file). LibraryFormatError naming the file when the grid is not one (thicknesses
        not increasing, a row with fewer than two valid nodes)."""
        cached = self.__dict__.get("_interpolator")  # not a field: a frozen dataclass's cache
        if cached is None:
            try:
                cached = ActuatorInterpolator(thickness_m=self.thickness_m, dV=self.dV, P=self.P, K=self.K)
            except ValueError as exc:
                raise LibraryFormatError(f"{self.path}: {exc}") from None
            self.__dict__["_interpolator"] = cached
        return cached

    @property
    def v0_m3(self) -> float:
        return float(self.attrs["v0_m3"])

    @property
    def G_Pa(self) -> float:
        return float(self.attrs["G_Pa"])

    @property
    def kappa_ref_per_m(self) -> float:
        return float(self.attrs["kappa_ref_per_m"])

    def checksum(self) -> str:
        if self.path is None:
            raise LibraryFormatError("library has no file to checksum")
        return file_sha256(self.path)


def resample(curves: Sequence[RawCurve], n_grid: int = DEFAULT_GRID_POINTS, *,
             v0_m3: float = V0_M3, G_Pa: float = G_PA, kappa_ref_per_m: float = KAPPA_REF_PER_M):
    """Resample raw curves onto the regular normalised grid (pure).

    Each curve is interpolated shape-preservingly (PCHIP) in dV at the grid nodes up
    to its last converged point; nodes beyond it are NaN.

    Returns
    -------
    thickness_m (n_t,), dV (n_v,), P (n_t, n_v), K (n_t, n_v), dV_max (n_t,)
    """
    curves = sorted(curves, key=lambda c: c.thickness_m)
    t = np.array([c.thickness_m for c in curves])
    if t.size == 0:
        raise LibraryFormatError("a library needs at least one curve")
    if np.any(np.diff(t) <= 0):
        raise LibraryFormatError("duplicate thickness in the library curves")
    if n_grid < 3:
        raise LibraryFormatError("n_grid must be at least 3")
    pts = [c.valid_points() for c in curves]
    for c, (dv, _, _) in zip(curves, pts):
        if dv.size < 3 or dv[0] != 0.0:
            raise LibraryFormatError(
                f"curve at t = {c.thickness_m * 1e3:g} mm needs >= 3 converged points from dv = 0")
    top = max(dv[-1] for dv, _, _ in pts) / v0_m3
    grid = np.linspace(0.0, top, n_grid)
    P = np.full((t.size, n_grid), np.nan)
    K = np.full((t.size, n_grid), np.nan)
    dV_max = np.empty(t.size)
    for i, (dv, p, k) in enumerate(pts):
        x = dv / v0_m3
        P[i] = curve_at(x, p / G_Pa, grid)
        K[i] = curve_at(x, k / kappa_ref_per_m, grid)
        dV_max[i] = grid[np.isfinite(P[i])][-1]
    return t, grid, P, K, dV_max


def _git_commit() -> str:
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _json_attr(value) -> str:
    return json.dumps(value, sort_keys=True, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def write_library(path, curves: Sequence[RawCurve], *, provenance: dict[str, Any] | None = None,
                  n_grid: int = DEFAULT_GRID_POINTS) -> Path:
    """Write a library file atomically (temporary file in the same folder, then rename).

    Parameters
    ----------
    path : path-like
        Destination ``.h5`` file.
    curves : sequence of RawCurve
        One FE curve per thickness.
    provenance : dict, optional
        How the curves were made. Recognised keys (each stored as a JSON attribute):
        ``geometry``, ``materials``, ``mesh`` (preset and sizes), ``solver``
        (tolerances and settings), ``source`` (e.g. ``"fe"`` or ``"synthetic"``),
        ``command``; any other key is stored too.
    n_grid : int
        Nodes of the regular dV grid.

    Returns
    -------
    Path
        The written file.
    """
    import h5py

    path = Path(path)
    provenance = dict(provenance or {})
    t, grid, P, K, dV_max = resample(curves, n_grid)
    curves = sorted(curves, key=lambda c: c.thickness_m)
    with atomic_output(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs.update({
                "schema": SCHEMA_NAME, "schema_version": SCHEMA_VERSION,
                "package_version": __version__, "git_commit": _git_commit(),
                "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "v0_m3": V0_M3, "G_Pa": G_PA, "kappa_ref_per_m": KAPPA_REF_PER_M,
                "normalisation": "dV = dv/v0, P = p/G, K = kappa/kappa_ref",
            })
            for key, value in provenance.items():
                f.attrs[key] = _json_attr(value)
            ts = f.create_dataset("thickness", data=t)
            ts.attrs["units"] = "m"
            ts.make_scale("thickness")
            g = f.create_group("grid")
            gv = g.create_dataset("dV", data=grid)
            gv.attrs["units"] = "1 (dv / v0)"
            gv.make_scale("dV")
            for name, data, units in (("P", P, "1 (p / G)"), ("K", K, "1 (kappa / kappa_ref)")):
                ds = g.create_dataset(name, data=data, compression="gzip", shuffle=True)
                ds.attrs["units"] = units
                ds.attrs["fill"] = "NaN beyond the row's valid range dV_max"
                ds.dims[0].attach_scale(ts)
                ds.dims[1].attach_scale(gv)
                ds.dims[0].label, ds.dims[1].label = "thickness", "dV"
            dm = g.create_dataset("dV_max", data=dV_max)
            dm.attrs["units"] = "1 (dv / v0)"
            dm.dims[0].attach_scale(ts)
            raw = f.create_group("raw")
            for i, c in enumerate(curves):
                rg = raw.create_group(f"{i:03d}")
                rg.attrs["thickness_m"] = c.thickness_m
                rg.attrs["stop_reason"] = c.stop_reason
                rg.attrs["plateau_pressure_Pa"] = c.plateau_pressure_Pa()
                rg.attrs["meta"] = _json_attr(c.meta)
                for name, data, units in (("volume_change", c.volume_change_m3, "m^3"),
                                          ("pressure", c.pressure_Pa, "Pa"),
                                          ("curvature", c.curvature_per_m, "1/m"),
                                          ("converged", c.converged, "1 (bool)")):
                    ds = rg.create_dataset(name, data=data)
                    ds.attrs["units"] = units
    return path


def _decode_attr(value):
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str) and value[:1] in "{[\"" :
        try:
            return json.loads(value)
        except json.JSONDecodeError:
            return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def read_library(path) -> ActuatorLibrary:
    """Read and check a library file.

    Raises
    ------
    LibraryFormatError
        If the file is missing, not HDF5, not an actuator library, or of an unknown
        major schema version.
    """
    import h5py

    path = Path(path)
    if path.is_dir():
        raise LibraryFormatError(f"{path} is a folder, not a library file")
    if not path.is_file():
        raise LibraryFormatError(f"library file not found: {path}")
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise LibraryFormatError(f"{path} cannot be read as HDF5 (not an HDF5 file, or a truncated or "
                                 f"damaged one)") from None
    with f:
        schema = _decode_attr(f.attrs.get("schema", ""))
        if schema != SCHEMA_NAME:
            raise LibraryFormatError(f"{path} is not an actuator library (schema {schema!r}, expected {SCHEMA_NAME!r})")
        if "schema_version" not in f.attrs:
            raise LibraryFormatError(f"{path} has no schema_version attribute")
        version = str(_decode_attr(f.attrs["schema_version"]))
        if version.split(".")[0] != SCHEMA_VERSION.split(".")[0]:
            raise LibraryFormatError(
                f"{path} has schema version {version}; this package reads {SCHEMA_VERSION.split('.')[0]}.x")
        attrs = {k: _decode_attr(v) for k, v in f.attrs.items()}
        _check_constants(attrs, path)
        try:
            raw = []
            for key in sorted(f["raw"]):
                rg = f["raw"][key]
                raw.append(RawCurve(
                    thickness_m=float(rg.attrs["thickness_m"]),
                    volume_change_m3=rg["volume_change"][()], pressure_Pa=rg["pressure"][()],
                    curvature_per_m=rg["curvature"][()], converged=rg["converged"][()],
                    stop_reason=str(_decode_attr(rg.attrs["stop_reason"])),
                    meta=_decode_attr(rg.attrs["meta"])))
            lib = ActuatorLibrary(
                thickness_m=f["thickness"][()], dV=f["grid/dV"][()], P=f["grid/P"][()],
                K=f["grid/K"][()], dV_max=f["grid/dV_max"][()], raw=tuple(raw), attrs=attrs, path=path)
        except KeyError as exc:
            what = exc.args[0] if exc.args else exc
            raise LibraryFormatError(f"{path} is missing a dataset or attribute ({what})") from None
        except (AttributeError, TypeError, ValueError) as exc:  # a group where a dataset belongs, ...
            raise LibraryFormatError(f"{path} has a malformed dataset or attribute ({exc})") from None
        except OSError as exc:  # h5py: a compressed chunk that does not decode
            raise LibraryFormatError(f"{path}: a dataset cannot be read, the file is damaged ({exc})") from None
    _check_grid(lib, path)
    return lib


#: The normalisation constants a library must record, and the package's values of them
#: (SPEC.md section 4: the same constants for every library and every system).
_CONSTANTS = {"v0_m3": V0_M3, "G_Pa": G_PA, "kappa_ref_per_m": KAPPA_REF_PER_M}


def _check_constants(attrs: dict, path) -> None:
    """The file's normalisation constants are the package's: the network and the designer
    read P, dV and K with the package's, so a file of others would be misread."""
    for key, expected in _CONSTANTS.items():
        if key not in attrs:
            raise LibraryFormatError(f"{path} is missing the attribute {key}")
        try:
            value = float(attrs[key])
        except (TypeError, ValueError):
            raise LibraryFormatError(f"{path}: attribute {key} is not a number ({attrs[key]!r})") from None
        if not math.isclose(value, expected, rel_tol=1e-9):
            raise LibraryFormatError(f"{path}: {key} = {value:.10g} differs from the package's {expected:.10g} "
                                     f"(its P, dV and K would be read with the wrong normalisation)")


def _check_grid(lib: "ActuatorLibrary", path) -> None:
    """The grid's shapes agree, the interpolator (built here, once) accepts it and the
    raw curves are the grid's rows: LibraryFormatError naming the file otherwise."""
    n_t, n_v = np.shape(lib.thickness_m), np.shape(lib.dV)
    shapes = {"thickness": n_t, "grid/dV": n_v, "grid/P": np.shape(lib.P), "grid/K": np.shape(lib.K),
              "grid/dV_max": np.shape(lib.dV_max)}
    if len(n_t) != 1 or len(n_v) != 1 or shapes["grid/P"] != n_t + n_v or shapes["grid/K"] != n_t + n_v \
            or shapes["grid/dV_max"] != n_t:
        raise LibraryFormatError(f"{path}: the grid's shapes do not fit together "
                                 f"(need thickness (n_t,), grid/dV (n_dV,), grid/P and grid/K (n_t, n_dV), "
                                 f"grid/dV_max (n_t,); got {shapes})")
    lib.interpolator()
    raw_t = np.array([c.thickness_m for c in lib.raw])
    if raw_t.shape != n_t or not np.allclose(raw_t, lib.thickness_m, rtol=0, atol=1e-12):
        raise LibraryFormatError(f"{path}: its raw curves (t = {', '.join(f'{t * 1e3:g}' for t in raw_t)} mm) "
                                 f"are not the rows of /thickness ({', '.join(f'{t * 1e3:g}' for t in lib.thickness_m)} mm)")
    # The grid is the resampling of the raw curves (`write_library`): a damaged or edited
    # dataset shows as a difference (the file stores no checksum of its own).
    try:
        _, dV, P, K, dV_max = resample(lib.raw, n_grid=n_v[0])
    except LibraryFormatError as exc:
        raise LibraryFormatError(f"{path}: {exc}") from None
    for name, ours, theirs in (("grid/dV", dV, lib.dV), ("grid/P", P, lib.P), ("grid/K", K, lib.K),
                               ("grid/dV_max", dV_max, lib.dV_max)):
        if not np.allclose(ours, theirs, rtol=1e-12, atol=0, equal_nan=True):
            raise LibraryFormatError(f"{path}: {name} is not the resampling of the raw curves "
                                     f"(a damaged or edited file)")


def synthetic_curves(thicknesses_m, n_points: int = 200) -> list[RawCurve]:
    """Analytic plateau-shaped curves, for tests and development (not physics).

    p(dV; t) rises to a peak at dV ~ 0.15, dips into a plateau and stiffens again;
    thicker actuators have a higher plateau and bend less per volume. The curve ends
    where K = 2, like the FE inflation.
    """
    out = []
    for t in np.atleast_1d(np.asarray(thicknesses_m, dtype=float)):
        s = (t - THICKNESS_MIN_M) / (THICKNESS_MAX_M - THICKNESS_MIN_M)  # 0 .. 1
        plateau = 0.6 + 1.0 * s                      # P = p/G
        dV_end = 1.6 + 1.4 * s                       # where K reaches 2
        dV = np.linspace(0.0, dV_end, n_points)
        P = plateau * (1 - np.exp(-dV / 0.04)) * (1 + 0.25 * np.exp(-dV / 0.3)) + 0.15 * dV ** 2
        K = 2.0 * (dV / dV_end) ** 1.3
        out.append(RawCurve(thickness_m=float(t), volume_change_m3=dV * V0_M3, pressure_Pa=P * G_PA,
                            curvature_per_m=K * KAPPA_REF_PER_M, converged=np.ones(n_points, bool),
                            stop_reason="curvature_reached", meta={"synthetic": True}))
    return out


def write_synthetic_library(path, thicknesses_m=None, **kw) -> Path:
    """Write a synthetic library (default: 6 thicknesses over [1.5, 4] mm)."""
    if thicknesses_m is None:
        thicknesses_m = np.linspace(THICKNESS_MIN_M, THICKNESS_MAX_M, 6)
    return write_library(path, synthetic_curves(thicknesses_m),
                         provenance={"source": "synthetic", "mesh": {"preset": "none"}}, **kw)
