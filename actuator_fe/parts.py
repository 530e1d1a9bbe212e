"""Per-thickness part files of a library build: what makes a build resumable.

A library build is a set of independent tasks, one per thickness. Each finished task
is kept as one small ``.npz`` part file, written atomically (temporary file in the same
folder, then ``os.replace``), so a build that is interrupted or killed can be rerun and
picks up every finished thickness. A part file is named and keyed by

- the thickness (in whole nanometres, so ``2.9e-3`` and ``0.0029`` are the same), and
- a fingerprint of everything else that determines the curve: the task kind (FE or a
  stand-in), the mesh preset and its parameters, the solver settings, the materials,
  the geometry defaults and `PART_FORMAT_VERSION`,

so a rebuild with other settings never reuses a stale part: it simply does not find
one. The fingerprint is also stored inside the part and checked on reading.

This module does file I/O only (numpy ``.npz`` + JSON); it knows nothing of the solver.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_output, write_bytes_atomic
from .library import RawCurve

#: Bumped when the content or meaning of a part file changes.
PART_FORMAT_VERSION = 1
#: Keys of a curve's ``meta`` that are measurements of the run, not of the physics
#: (two builds of the same library differ in these only).
TIMING_META_KEYS = frozenset({"wall_time_s", "peak_rss_MiB", "host", "pid", "worker", "threads",
                              "solver_wall_time_s", "solver_timings", "mesh_time_s"})

_IGNORE_ALL = "# Part files of library builds (actuator_fe.parts); not for version control.\n*\n"


class PartFileError(ValueError):
    """A part file is unreadable or belongs to another build configuration."""


def canonical_json(value: Any) -> str:
    """Deterministic JSON (sorted keys, arrays as lists, floats as repr)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"),
                      default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def fingerprint(config: dict[str, Any]) -> str:
    """A short stable hash of a build configuration (16 hex digits)."""
    payload = canonical_json({"part_format": PART_FORMAT_VERSION, **config})
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def thickness_nm(thickness_m: float) -> int:
    """Thickness rounded to whole nanometres, the key of a part [nm]."""
    return int(round(float(thickness_m) * 1e9))


def part_name(thickness_m: float, key: str) -> str:
    """File name of the part for a thickness and configuration fingerprint."""
    return f"t{thickness_nm(thickness_m):08d}nm-{key}.npz"


def prepare_parts_dir(path) -> Path:
    """Create the parts folder (with a ``.gitignore`` that ignores all of it)."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    ignore = path / ".gitignore"
    if not ignore.exists():
        write_bytes_atomic(ignore, _IGNORE_ALL.encode())
    return path


def write_part(parts_dir, curve: RawCurve, *, key: str, config: dict[str, Any]) -> Path:
    """Write one finished thickness atomically.

    Parameters
    ----------
    parts_dir : path-like
        Folder of the build's part files (created if missing).
    curve : RawCurve
        The thickness's result (SI units).
    key : str
        ``fingerprint(config)``.
    config : dict
        The configuration the key was made from (stored for inspection).

    Returns
    -------
    Path
        The part file.
    """
    parts_dir = prepare_parts_dir(parts_dir)
    path = parts_dir / part_name(curve.thickness_m, key)
    header = {"part_format": PART_FORMAT_VERSION, "key": key, "config": config,
              "thickness_m": curve.thickness_m, "stop_reason": curve.stop_reason, "meta": curve.meta}
    with atomic_output(path, mode=0o600) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, volume_change_m3=curve.volume_change_m3, pressure_Pa=curve.pressure_Pa,
                 curvature_per_m=curve.curvature_per_m, converged=curve.converged,
                 header=np.array(canonical_json(header)))
    return path


def read_part(path, *, key: str | None = None) -> RawCurve:
    """Read a part file back into a `RawCurve`.

    Raises
    ------
    PartFileError
        If the file is not a part, has another format version, or (given ``key``)
        was made with another configuration.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            arrays = {name: z[name] for name in
                      ("volume_change_m3", "pressure_Pa", "curvature_per_m", "converged")}
    except (OSError, ValueError, KeyError) as exc:
        raise PartFileError(f"unreadable part file {path}: {exc}") from None
    if header.get("part_format") != PART_FORMAT_VERSION:
        raise PartFileError(f"{path}: part format {header.get('part_format')!r}, expected {PART_FORMAT_VERSION}")
    if key is not None and header.get("key") != key:
        raise PartFileError(f"{path}: made with configuration {header.get('key')}, not {key}")
    return RawCurve(thickness_m=float(header["thickness_m"]), stop_reason=str(header["stop_reason"]),
                    meta=dict(header["meta"]), **arrays)


def find_part(parts_dir, thickness_m: float, key: str) -> RawCurve | None:
    """The kept result for a thickness and configuration, or None.

    A part that exists but cannot be read (it cannot be half-written, but it may have
    been tampered with) is treated as missing, so the thickness is recomputed.
    """
    path = Path(parts_dir) / part_name(thickness_m, key)
    if not path.is_file():
        return None
    try:
        return read_part(path, key=key)
    except PartFileError:
        return None
