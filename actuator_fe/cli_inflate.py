"""`python -m actuator_fe inflate`: one inflation curve of the PneuNet actuator.

Writes into ``--out``:

- ``curves.csv``: one row per converged step, units in the column names
  (``volume_change_m3``, ``pressure_Pa``, ``curvature_per_m``) plus the normalised
  ``dV = dv/v0``, ``P = p/G``, ``K = kappa/kappa_ref`` and the Newton counts;
- ``curves.json``: the same arrays, the stop reason, the settings, the mesh description
  and timings;
- ``curves.png``: P(dV) and K(dV), like the paper's Fig. 2d, e;
- with ``--vtu``: ``vtu/inflation.pvd`` and one ``.vtu`` per step (ParaView).

Exit status 0 when the curve ended at a physical stop (curvature, volume or Gent
limit), 1 when the solver stopped on a numerical failure (the files are written
anyway), 2 for bad arguments.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from pathlib import Path

import numpy as np

from actuator_fe.atomic import write_text_atomic
from actuator_fe.cli_base import UsageError, check_creatable, is_terminal, writable_folder
from actuator_fe.cli_solver import add_solver_arguments, check_threads, solver_overrides
from actuator_fe.interrupts import check_interrupt
from actuator_fe.constants import G_PA, KAPPA_REF_PER_M, V0_M3
from actuator_fe.mesh_presets import PRESETS

HELP = "inflate one actuator (thickness in mm) under volume control and write its p-dv and kappa-dv curves"

PRESET_NAMES = tuple(PRESETS)
#: How far --thickness may be from a mesh file's own thickness [mm]: mesh file names give
#: t to three decimals (actuator_t2.571_...), so the name's value is accepted.
THICKNESS_MATCH_MM = 5e-4


def add_arguments(parser) -> None:
    parser.add_argument("--thickness", type=float, required=True, metavar="MM",
                        help="top-layer thickness t [mm], in [1.5, 4.0]")
    parser.add_argument("--mesh", default="library",
                        help=f"mesh preset ({', '.join(PRESETS)}) or an actuator .msh file with its .json "
                             "sidecar, as `actuator_fe meshes` writes them, meshed at --thickness and with "
                             "--half or --full as given (default: library)")
    parser.add_argument("--out", required=True, help="output folder (created if missing)")
    half = parser.add_mutually_exclusive_group()
    half.add_argument("--half", dest="half", action="store_true", default=True,
                      help="half model y >= 0 with a symmetry plane (default)")
    half.add_argument("--full", dest="half", action="store_false", help="full model")
    parser.add_argument("--vtu", action="store_true", help="also write ParaView .vtu files per step and a .pvd")
    add_solver_arguments(parser)
    parser.add_argument("--k-stop", type=float, default=2.0, metavar="K",
                        help="stop at this normalised curvature kappa/kappa_ref (default: 2)")
    parser.add_argument("--threads", type=int, default=0, metavar="N",
                        help="BLAS/PARDISO/numba threads, at most 1024 (default 0: the environment's). In the default "
                             "reproducible mode a curve repeats bit for bit, on one thread or two; with "
                             "--reproducible no, PARDISO's rounding on two threads varies from run to run, "
                             "and at a crease-like spot that can change where a curve stops")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _check_args(args) -> dict:
    """Check the arguments (`UsageError` names a bad one); returns the solver options'
    `InflationSettings` overrides. ``--out`` is made later, once the mesh has loaded."""
    if not (math.isfinite(args.thickness) and 1.5 <= args.thickness <= 4.0):
        raise UsageError(f"--thickness must be in [1.5, 4.0] mm (got {args.thickness:g})")
    mesh_path = Path(args.mesh)
    if args.mesh not in PRESET_NAMES and mesh_path.suffix != ".msh":
        raise UsageError(f"--mesh must be one of {', '.join(PRESET_NAMES)} or a .msh file (got {args.mesh!r})")
    if mesh_path.suffix == ".msh":
        if not mesh_path.exists():
            raise UsageError(f"--mesh file {args.mesh} does not exist")
        if not mesh_path.is_file():
            raise UsageError(f"--mesh {args.mesh} is not a file")
        if not mesh_path.with_suffix(".json").is_file():  # without it: no symmetry plane, no geometry
            raise UsageError(f"--mesh {args.mesh} has no sidecar {mesh_path.with_suffix('.json').name} "
                             "(its symmetry plane and geometry; `actuator_fe meshes` writes both)")
    overrides = solver_overrides(args)
    if not (0 < args.k_stop < math.inf):
        raise UsageError(f"--k-stop must be finite and > 0 (got {args.k_stop:g})")
    check_threads(args.threads)
    check_creatable(args.out, "--out")  # now, not after the meshing; made once all else is checked
    return overrides


def _load_mesh(args):
    """The committed mesh when one matches (no gmsh needed), else build it with gmsh; a
    .msh file must be the actuator that ``--thickness`` and ``--half``/``--full`` say."""
    if not args.mesh.endswith(".msh"):
        from actuator_fe.meshing import actuator_mesh

        return actuator_mesh(args.thickness, preset=args.mesh, half=args.half)
    from actuator_fe.mesh_io import read_msh

    try:
        tagged = read_msh(args.mesh)
    except json.JSONDecodeError:
        raise UsageError(f"--mesh {args.mesh} cannot be read (its .json sidecar is not valid JSON)") from None
    except (OSError, ValueError, IndexError, KeyError) as exc:  # not gmsh, truncated, groups missing
        raise UsageError(f"--mesh {args.mesh} cannot be read ({exc})") from None
    meta = tagged.meta or {}
    t_m = (meta.get("geometry") or {}).get("thickness_m") if isinstance(meta.get("geometry"), dict) else None
    if meta.get("kind") != "actuator" or not isinstance(t_m, (int, float)):
        raise UsageError(f"--mesh {args.mesh} is not an actuator mesh (its sidecar gives no actuator geometry)")
    if abs(t_m * 1e3 - args.thickness) > THICKNESS_MATCH_MM:
        raise UsageError(f"--thickness {args.thickness:.10g} mm disagrees with --mesh {args.mesh} "
                         f"(meshed at t = {t_m * 1e3:.10g} mm)")
    if "half" in meta and bool(meta["half"]) != bool(args.half):
        raise UsageError(f"--mesh {args.mesh} is a {'half' if meta['half'] else 'full'} model: give "
                         f"{'--half (the default)' if meta['half'] else '--full'}")
    if args.half and not tagged.symmetry:
        raise UsageError(f"--mesh {args.mesh}: its sidecar has no symmetry plane for a half model")
    args.thickness = t_m * 1e3  # the mesh's own, to all its digits, in the outputs
    return tagged


#: What an inflation writes into ``--out`` (the previous run's removed when a new run has
#: its curves, so that a folder never mixes two runs).
OUTPUTS = ("curves.csv", "curves.json", "curves.png")
#: Where a run writes its files (moved into ``--out`` at the end).
STAGING = ".inflate-partial"


def _replace_previous(out: Path, staging: Path) -> None:
    """The previous run's files out, this run's (in ``staging``) in: unlinks and renames."""
    try:
        _clear_previous(out)
    except UsageError as exc:
        raise UsageError(f"{exc}; this run's files are in {staging}") from None
    for name in OUTPUTS:
        if (staging / name).is_file():
            (staging / name).replace(out / name)
    if (staging / "vtu").is_dir():
        (out / "vtu").mkdir(exist_ok=True)
        for f in sorted((staging / "vtu").iterdir()):
            f.replace(out / "vtu" / f.name)
    _remove_tree(staging)


def _remove_tree(folder: Path) -> None:
    import shutil

    if folder.is_dir():
        shutil.rmtree(folder, ignore_errors=True)


def _clear_previous(out: Path) -> None:
    """Remove an earlier inflation's files from ``out``: `OUTPUTS` and the ParaView
    series in ``out/vtu`` (``inflation.pvd`` and ``inflation_NNNN.vtu``), nothing else."""
    import re

    try:
        for name in OUTPUTS:
            if (out / name).is_file():
                (out / name).unlink()
        vtu = out / "vtu"
        if vtu.is_dir():
            for f in vtu.iterdir():
                if f.is_file() and (f.name == "inflation.pvd" or re.fullmatch(r"inflation_\d{4,}\.vtu", f.name)):
                    f.unlink()
    except OSError as exc:
        raise UsageError(f"--out {out}: the previous run's files cannot be removed ({exc.strerror})") from None


def _progress_bar(k_stop: float, enabled: bool, every: int = 10):
    """A tqdm bar on a terminal; into a log file (stderr not a terminal), a plain line
    every ``every`` steps instead of the bar's carriage-return redraws."""
    if not enabled:
        return None, None
    if not is_terminal(sys.stderr):
        def plain(info):
            if info["step"] % every == 0:
                print(f"inflate: step {info['step']}, dV {info['dV']:.3f}, "
                      f"P {info['pressure_Pa'] / G_PA:.3f}, K {info['K']:.3f}, {info['iterations']} its",
                      file=sys.stderr, flush=True)
        return None, plain
    from tqdm import tqdm

    bar = tqdm(total=k_stop, unit="K", file=sys.stderr, dynamic_ncols=True,
               bar_format="{l_bar}{bar}| K {n:.3f}/{total:.2f} [{elapsed}<{remaining}{postfix}]")

    def update(info):
        k = info["K"] if np.isfinite(info["K"]) else 0.0
        bar.n = float(min(max(k, 0.0), k_stop))
        bar.set_postfix_str(f"step {info['step']}, dV {info['dV']:.3f}, P {info['pressure_Pa'] / G_PA:.3f}, "
                            f"{info['iterations']} its")
        bar.refresh()

    return bar, update


def _write_outputs(out: Path, result, tagged, args) -> None:
    dv = result.volume_change_m3
    P = result.pressure_Pa / G_PA
    K = result.curvature_per_m / KAPPA_REF_PER_M
    cols = {"volume_change_m3": dv, "dV": dv / V0_M3, "pressure_Pa": result.pressure_Pa, "P": P,
            "curvature_per_m": result.curvature_per_m, "K": K, "converged": result.converged.astype(int),
            "newton_iterations": result.newton_iterations, "residual_norm": result.residual_norms,
            "gent_lock_fraction": result.gent_fraction}
    text = io.StringIO(newline="")
    w = csv.writer(text)
    w.writerow(list(cols))
    for row in zip(*cols.values()):
        w.writerow([f"{v:.10g}" if isinstance(v, (float, np.floating)) else int(v) for v in row])
    write_text_atomic(out / "curves.csv", text.getvalue())
    meta = {k: v for k, v in (tagged.meta or {}).items() if isinstance(v, (int, float, str, bool, dict, list))}
    doc = {"thickness_mm": args.thickness, "mesh": args.mesh, "half": bool(args.half), "threads": args.threads,
           "units": {"volume_change_m3": "m^3", "pressure_Pa": "Pa", "curvature_per_m": "1/m",
                     "dV": "dv / v0, v0 = 4078.125 mm^3", "P": "p / G, G = 19.43 kPa",
                     "K": "kappa / kappa_ref, kappa_ref = pi / 75 mm",
                     "gent_lock_fraction": "max (I1bar - 3) / Jm in the Ecoflex"},
           "stop_reason": result.stop_reason, "success": result.success, "message": result.message,
           "n_dofs": result.n_dofs, "wall_time_s": result.wall_time_s, "volume_factor": result.volume_factor,
           "timings": result.timings, "settings": result.settings, "mesh_meta": meta,
           "curves": {k: np.asarray(v).tolist() for k, v in cols.items()}}
    write_text_atomic(out / "curves.json", json.dumps(doc, indent=1, default=float))
    from actuator_fe.library import describe_stop
    from actuator_fe.plot_curves import save_curves_png

    save_curves_png(out / "curves.png", dv / V0_M3, P, K,
                    title=f"t = {args.thickness:g} mm, mesh {args.mesh}; stop: "
                          f"{describe_stop(str(result.stop_reason), result.message).replace('_', ' ')}")


def _vtu_writer(folder: Path, tagged):
    """The solver's ``on_step`` callback that writes each converged step to ParaView."""
    from actuator_fe.vtu import VtuSeries

    material_index = np.zeros(tagged.mesh.nelements, dtype=np.int32)
    material_index[np.asarray(tagged.subdomain("elite"))] = 1
    series = VtuSeries(folder, tagged.mesh, material_index)
    nv = tagged.mesh.nvertices

    def on_step(problem, z, info):
        series.write(info["dV"], problem.nodal_displacement(z)[:nv], cell_data=problem.element_fields(z))
    return on_step


def run(args) -> int:
    overrides = _check_args(args)
    from actuator_fe.build import library_settings, limit_threads

    settings = library_settings(curvature_stop=args.k_stop, **overrides)  # the library build's: the same curve
    limit_threads(args.threads)
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.solver import inflate

    tagged = _load_mesh(args)
    out = Path(args.out)
    if (out / "vtu").exists() and not (out / "vtu").is_dir():
        raise UsageError(f"--out {out}: {out / 'vtu'} exists and is not a folder (the ParaView series goes there)")
    made = [f for f in (out, *out.parents) if not f.exists()]  # what writable_folder creates, deepest first
    args.out = writable_folder(out, "--out")  # made only once everything else is checked
    # This run's files (its curves and the ParaView series, written step by step) go into
    # a staging folder, and replace the previous run's only at the end, by renames: an
    # interrupted rerun leaves the earlier results as they were.
    staging = args.out / STAGING
    _remove_tree(staging)
    staging.mkdir()
    on_step = _vtu_writer(staging / "vtu", tagged) if args.vtu else None
    bar, update = _progress_bar(args.k_stop, not args.no_progress)

    def progress(info):
        check_interrupt()  # one that a compiled kernel swallowed
        if update is not None:
            update(info)

    try:
        result = inflate(tagged, {"ecoflex": ecoflex(), "elite": elite_double()}, settings,
                         progress=progress, on_step=on_step)
        _write_outputs(staging, result, tagged, args)
    except BaseException:
        _remove_tree(staging)
        for folder in made:  # the folders this run made, while they are empty
            try:
                folder.rmdir()
            except OSError:
                break
        raise
    finally:
        if bar is not None:
            bar.close()
    _replace_previous(args.out, staging)
    print(f"{result.stop_reason}: {result.message}; {len(result.volume_change_m3)} points, "
          f"{result.n_dofs} dofs, {result.wall_time_s:.1f} s -> {args.out}", file=sys.stderr)
    return 0 if result.success else 1
