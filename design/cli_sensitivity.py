"""`python -m design sensitivity RESULTS_DIR`: Z over input pressure and duration.

Reads RESULTS_DIR/design.json, maps the design's objective over p_input in 0-320 kPa and
t_input in 0-12.5 s (the paper's Fig. S17a) with the tubes fixed, and writes
RESULTS_DIR/sensitivity.png and RESULTS_DIR/sensitivity.json (for a two-target design,
sensitivity-1.* or sensitivity-2.*, by ``--response``).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from actuator_fe.cli_base import UsageError

HELP = "map Z of a found design over input pressure (0-320 kPa) and duration (0-12.5 s)"
#: Most grid points of one map (one batch of systems; about 0.9 GB at this size for four
#: actuators and the design loop's output times).
MAX_SYSTEMS = 20000


def add_arguments(parser):
    parser.add_argument("design", help="results folder holding design.json (e.g. results/fig5a)")
    parser.add_argument("--library", help="actuator library .h5 (default: the one design.json names, "
                                          "else the shipped library if it is the design's)")
    parser.add_argument("--n-pressure", type=int, default=33, help="grid points in pressure (default 33)")
    parser.add_argument("--n-duration", type=int, default=26, help="grid points in duration (default 26)")
    parser.add_argument("--p-max-kPa", type=float, default=320.0, help="largest pressure [kPa]")
    parser.add_argument("--t-max-s", type=float, default=12.5, help="longest pulse [s]")
    parser.add_argument("--response", type=int, default=1, help="two-target designs: which target (1 or 2)")


def run(args) -> int:
    from design.folder_lock import folder_lock
    from design.record_check import RecordError, check_record
    from design.results_io import read_design

    folder = Path(args.design)
    if args.n_pressure < 2 or args.n_duration < 2:
        raise UsageError("--n-pressure and --n-duration must be >= 2")
    if args.n_pressure * args.n_duration > MAX_SYSTEMS:
        raise UsageError(f"--n-pressure x --n-duration must be at most {MAX_SYSTEMS} grid points, "
                         f"got {args.n_pressure * args.n_duration}")
    if not (math.isfinite(args.p_max_kPa) and math.isfinite(args.t_max_s)
            and args.p_max_kPa > 0 and args.t_max_s > 0):
        raise UsageError("--p-max-kPa and --t-max-s must be finite and positive")
    rec = read_design(folder)
    with folder_lock(folder, "design folder"):  # not while a design run rewrites it
        two = "responses" in rec
        if args.response not in (1, 2) or (args.response == 2 and not two):
            raise UsageError(f"--response must be 1{' or 2' if two else ''}, got {args.response}")
        try:
            check_record(rec, response=args.response - 1)
        except RecordError as exc:
            raise UsageError(f"{folder / 'design.json'} is not a usable design record: {exc}") from None
        return _map(folder, rec, args)


def _map(folder, rec, args) -> int:
    from actuator_fe.atomic import atomic_outputs
    from actuator_fe.library import file_sha256, read_library
    from design import plots
    from design.cli_run import resolve_library
    from design.results_io import json_text
    from design.sensitivity import design_from_record, sensitivity_map

    lib_rec = rec.get("library") if isinstance(rec.get("library"), dict) else {}
    lib_arg = args.library
    if lib_arg is None and isinstance(lib_rec.get("path"), str) and Path(lib_rec["path"]).is_file():
        lib_arg = lib_rec["path"]
    lib_path = resolve_library(lib_arg)
    interp = read_library(lib_path).interpolator()  # first: it names a folder as one
    sha = file_sha256(lib_path)
    two = "responses" in rec
    k = args.response - 1  # checked in `run`
    try:
        problem, cand = design_from_record(rec, interp, response=k)
        pulse = rec["responses"][k] if two else rec
        point = (float(pulse["p_input_kPa"]), float(pulse["t_input_s"]))
    except UsageError:
        raise
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
        what = f"missing field {exc}" if isinstance(exc, KeyError) else str(exc)
        raise UsageError(f"{folder / 'design.json'} is not a usable design record ({what})") from None
    if sha != lib_rec.get("sha256"):
        if args.library is None:  # the design's own library was not found: never map another silently
            if not lib_rec.get("sha256"):
                why = "design.json records no library"
            elif lib_arg == lib_rec.get("path"):
                why = "it has changed since the design (checksum)"
            else:
                why = f"design.json names {lib_rec.get('path')!r}, which is not there"
            raise UsageError(f"the library {lib_path} is not the design's ({why}): "
                             "pass --library PATH to map the design on this or another library")
        print(f"warning: library {lib_path} differs from the design's (checksum)", file=sys.stderr)
    p = np.linspace(0.0, args.p_max_kPa, args.n_pressure)
    t = np.linspace(0.0, args.t_max_s, args.n_duration)
    t0 = time.perf_counter()
    smap = sensitivity_map(problem, cand, p, t)
    wall = time.perf_counter() - t0
    stem = f"sensitivity-{args.response}" if two else "sensitivity"  # one map per target
    z_design = rec["responses"][k]["Z"] if two else rec.get("Z")
    title = f"{rec.get('name', folder.name)}" + (f" (target {k + 1})" if two else "") + (
        f": design Z = {z_design:.4f}" if isinstance(z_design, (int, float)) else "")
    limit = rec.get("reynolds_limit")
    limit = float(limit) if isinstance(limit, (int, float)) and not isinstance(limit, bool) else None
    over = (smap.peak_reynolds > limit) if limit else np.zeros(smap.Z.shape, bool)  # NaN: not over
    # the map and its numbers replace the previous pair together (an interruption leaves
    # the old pair or the new one, never one of each)
    with atomic_outputs(folder / f"{stem}.png", folder / f"{stem}.json") as (png_tmp, json_tmp):
        plots.save_sensitivity(png_tmp, p, t, smap.Z, design_point=point, title=title,
                               over_limit=over, reynolds_limit=limit)
        json_tmp.write_text(json_text({
            "design": str(folder / "design.json"), "library": {"path": str(lib_path), "sha256": sha},
            "p_input_kPa": p, "t_input_s": t, "Z": smap.Z, "simulation_ok": smap.ok, "d_max": smap.d_max,
            "peak_reynolds": smap.peak_reynolds, "reynolds_limit": limit,
            "design_point": {"p_input_kPa": point[0], "t_input_s": point[1]},
            "systems": int(p.size * t.size), "wall_time_s": wall}))
    admissible = np.where(over, np.nan, smap.Z)
    counts = f"{np.count_nonzero(~smap.ok)} left the library's range"
    if limit:
        counts += f", {np.count_nonzero(over)} exceeded the design's reynolds_limit = {limit:g}"
    if np.isfinite(admissible).any():
        i, j = np.unravel_index(np.nanargmin(admissible), admissible.shape)
        best = f"smallest Z = {admissible[i, j]:.4f} at {p[i]:.4g} kPa, {t[j]:.4g} s"
    else:
        best = "no point of the grid stayed in range" + (" and within the limit" if limit else "")
    print(f"{p.size * t.size} systems in {wall:.1f} s; {counts}; {best} "
          f"(design: {point[0]:.4g} kPa, {point[1]:.4g} s)")
    print(f"wrote {folder / (stem + '.png')}, {folder / (stem + '.json')}")
    return 0
