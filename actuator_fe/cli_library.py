"""`python -m actuator_fe library`: build the actuator library by FE (`make library`)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

from .atomic import write_text_atomic
from .cli_base import UsageError, writable_folder
from .cli_solver import add_solver_arguments, check_threads, solver_overrides

#: Most nodes of the library's dV grid (the default is 1201; 1e8 took 15 GiB at the end of
#: a build).
MAX_GRID_POINTS = 100_000
#: The most thicknesses one build takes (--count, --thickness): 2.5 um apart over [1.5, 4] mm.
MAX_THICKNESSES = 1000

HELP = ("Build the actuator response library (FE inflation per top-layer thickness) into an "
        "HDF5 file; resumable, parallel (local processes or a Dask cluster)")


def add_arguments(parser) -> None:
    from .build import DEFAULT_COUNT, DEFAULT_PRESET
    from .library import DEFAULT_GRID_POINTS
    from .mesh_presets import PRESETS

    parser.add_argument("--mesh", default=DEFAULT_PRESET, metavar="PRESET",
                        help=f"mesh preset: {', '.join(PRESETS)} (default {DEFAULT_PRESET})")
    parser.add_argument("--out", default="library/actuators.h5", metavar="PATH",
                        help="library file to write (default library/actuators.h5)")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--thickness", nargs="+", type=float, metavar="T_MM",
                       help="top-layer thicknesses [mm] in [1.5, 4.0]")
    which.add_argument("--count", type=int, metavar="N",
                       help=f"N thicknesses evenly spaced over [1.5, 4.0] mm (default {DEFAULT_COUNT}, "
                            f"at most {MAX_THICKNESSES})")
    parser.add_argument("--workers", type=int, default=2, metavar="N",
                        help="local worker processes (default 2; 0 runs in this process)")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="BLAS/PARDISO threads per worker, at most 1024 (default: cores / workers; 0: the "
                             "environment's setting; with --scheduler: the cluster's setting)")
    parser.add_argument("--scheduler", default=None, metavar="ADDR",
                        help="run the tasks on a Dask distributed cluster at ADDR (tcp://host:port)")
    parser.add_argument("--parts", default=None, metavar="DIR",
                        help="folder of the per-thickness part files (default: <out folder>/.parts)")
    parser.add_argument("--schedule-from", default="auto", metavar="H5",
                        help="start the tasks longest first by the task times recorded in this library file "
                             "(same mesh preset); 'none': coarse to fine in t (default: --out, if it exists)")
    add_solver_arguments(parser)
    parser.add_argument("--grid", type=int, default=DEFAULT_GRID_POINTS, metavar="N",
                        help=f"nodes of the regular dV grid (default {DEFAULT_GRID_POINTS}, "
                             f"at most {MAX_GRID_POINTS})")
    parser.add_argument("--figures", default=None, metavar="DIR",
                        help="folder for the figures (default: <out folder>/figures, unless that holds another "
                             "library's figures)")
    parser.add_argument("--no-figures", action="store_true", help="do not draw figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--from-parts", nargs="?", const="auto", default=None, metavar="KEY",
                        help="compute nothing: write the library from the kept part files (of configuration "
                             "KEY, default the most common), with the configuration stored in them")
    parser.add_argument("--source", choices=("fe", "synthetic"), default="fe",
                        help="fe (default), or synthetic: analytic stand-in curves for testing the build")


def _command_line() -> str:
    return shlex.join(["python", "-m", "actuator_fe", *sys.argv[1:]])


def _check_args(args, overrides: dict) -> None:
    """The checks that need no build plan (`UsageError` names the bad argument);
    ``overrides`` are the solver options given (`solver_overrides`)."""
    import math

    from .mesh_presets import PRESETS

    if args.thickness is not None and len(args.thickness) > MAX_THICKNESSES:
        raise UsageError(f"--thickness takes at most {MAX_THICKNESSES} values (got {len(args.thickness)})")
    outside = [t for t in args.thickness or () if not (math.isfinite(t) and 1.5 <= t <= 4.0)]
    if outside:
        raise UsageError(f"--thickness values must be in [1.5, 4.0] mm (got {' '.join(f'{t:g}' for t in outside)})")
    if args.thickness is not None and len(set(args.thickness)) != len(args.thickness):
        from collections import Counter

        twice = sorted(t for t, n in Counter(args.thickness).items() if n > 1)
        raise UsageError(f"--thickness lists {' '.join(f'{t:g}' for t in twice)} more than once")
    if args.count is not None and not 2 <= args.count <= MAX_THICKNESSES:
        raise UsageError(f"--count must be in [2, {MAX_THICKNESSES}] (got {args.count})")
    if not 3 <= args.grid <= MAX_GRID_POINTS:
        raise UsageError(f"--grid must be in [3, {MAX_GRID_POINTS}] (got {args.grid})")
    if args.workers < 0:
        raise UsageError(f"--workers must be >= 0 (got {args.workers})")
    check_threads(args.threads)
    if args.mesh not in PRESETS:
        raise UsageError(f"--mesh must be one of {', '.join(PRESETS)} (got {args.mesh!r})")
    out = Path(args.out)
    if out.suffix not in (".h5", ".hdf5"):
        raise UsageError(f"--out must name an .h5 file (got {args.out})")
    if out.is_dir():
        raise UsageError(f"--out {out} is a folder, not a library file")
    if out.is_file():  # a rebuild replaces a library; anything else is someone's file
        import h5py

        if not h5py.is_hdf5(out):
            raise UsageError(f"--out {out} exists and is not an HDF5 library file; "
                             "remove it or choose another path")
    if args.schedule_from not in ("auto", "none"):
        if not Path(args.schedule_from).is_file():
            raise UsageError(f"--schedule-from: no such library file {args.schedule_from}")
        from .library import LibraryFormatError, read_library

        try:  # named on purpose: say so if it cannot serve, rather than fall back silently
            read_library(args.schedule_from)
        except (LibraryFormatError, OSError) as exc:
            raise UsageError(f"--schedule-from {args.schedule_from}: {exc}") from None
    if args.figures is not None and args.no_figures:
        raise UsageError("give --figures or --no-figures, not both")
    if args.from_parts:  # the parts' own configuration is used: say so rather than ignore these
        from .build import DEFAULT_PRESET

        given = [flag for flag, on in (("--count", args.count is not None), ("--mesh", args.mesh != DEFAULT_PRESET),
                                       ("--scheduler", args.scheduler is not None),
                                       ("--source", args.source != "fe"),
                                       ("--schedule-from", args.schedule_from != "auto"),
                                       ("solver options", bool(overrides)))
                 if on]
        if given:
            raise UsageError(f"--from-parts writes the library from the part files' own configuration; "
                             f"{', '.join(given)} cannot change it (drop them)")


#: In a figures folder: the name of the library file whose figures it holds.
FIGURES_OWNER = ".library"


def _figures_folder(args, out: Path) -> Path:
    return Path(args.figures) if args.figures else out.parent / "figures"


def _check_figures_owner(figdir: Path, out: Path, args) -> None:
    """Refuse to draw over the figures of another library file (two libraries in one
    folder share its default ``figures/``)."""
    owner = figdir / FIGURES_OWNER
    try:
        name = owner.read_text().strip() if owner.is_file() else None
    except OSError:
        name = None
    if name is not None and name != out.name:
        flag = f"--figures {args.figures}" if args.figures else f"--out {args.out}: its figures folder {figdir}"
        raise UsageError(f"{flag} holds the figures of {name}; give another --figures DIR or --no-figures")


def _guard_shipped(plan, args) -> None:
    """Refuse to replace a library that ships in the repository's ``library/`` folder by
    a build of another configuration (`make library` has the same check)."""
    import numpy as np

    from .library import LibraryFormatError, default_library_path, read_library

    shipped = default_library_path()
    out = plan.out.resolve()
    if out.parent != shipped.parent:
        return
    if out.is_file():
        try:
            build = read_library(out).attrs.get("build") or {}
            recorded = np.asarray(build.get("thicknesses_requested_m", []), float)
            planned = np.asarray(plan.thicknesses_m, float)
            same = (build.get("config_key") == plan.key and build.get("n_grid") == plan.n_grid
                    and recorded.shape == planned.shape and np.allclose(recorded, planned, rtol=1e-12, atol=0))
        except (LibraryFormatError, OSError, TypeError, ValueError):
            same = False
        if not same:
            raise UsageError(f"--out {args.out} is a library of the repository's {shipped.parent.name}/ folder, "
                             f"built with another configuration (settings, thicknesses or grid); write this "
                             f"build to another file (remove that one first to replace it)")


def run(args) -> int:
    from .build import BuildError, library_settings, plan_build, run_build, summary_table

    if args.thickness is not None:
        thicknesses = [t * 1e-3 for t in args.thickness]
    else:
        thicknesses = None
    overrides = solver_overrides(args)
    _check_args(args, overrides)
    out = Path(args.out)
    client = None  # the Dask client of --scheduler
    try:
        if args.from_parts:
            from .build import default_parts_dir, plan_from_parts

            plan = plan_from_parts(out=out, parts_dir=args.parts or default_parts_dir(out),
                                   key=None if args.from_parts == "auto" else args.from_parts,
                                   thicknesses_m=thicknesses, n_grid=args.grid, command=_command_line())
        else:
            settings = library_settings(**overrides) if overrides else None
            plan = plan_build(out=out, thicknesses_m=thicknesses, count=args.count, preset=args.mesh,
                              source=args.source, settings=settings, parts_dir=args.parts, n_grid=args.grid,
                              command=_command_line(),
                              schedule_from={"auto": "auto", "none": None}.get(args.schedule_from,
                                                                               args.schedule_from))
        _guard_shipped(plan, args)
        if args.scheduler is not None and not args.from_parts:  # reached before anything is written
            from .build import connect_scheduler

            client = connect_scheduler(args.scheduler)
        writable_folder(out.parent, f"--out {out}: its folder")
        if not args.no_figures:  # checked now, not after hours of FE
            figdir = _figures_folder(args, out)
            _check_figures_owner(figdir, out, args)
            writable_folder(figdir, "--figures" if args.figures else f"--out {out}: the figures folder")
        if not args.from_parts:  # the build writes its part files there as it goes
            from .build import default_parts_dir

            writable_folder(Path(args.parts) if args.parts else default_parts_dir(out),
                             "--parts" if args.parts else f"--out {out}: the part-file folder")
        report = run_build(plan, workers=0 if args.from_parts else args.workers, threads=args.threads,
                           scheduler=client, progress=not args.no_progress)
    except BuildError as exc:
        raise UsageError(str(exc)) from None
    finally:
        if client is not None:
            client.close()
    print(summary_table(report), file=sys.stderr)
    if report.path is None:
        print("no thickness produced a usable curve; no library written", file=sys.stderr)
        return 1
    print(f"wrote {report.path}", file=sys.stderr)
    if not args.no_figures:
        from .plot_library import write_figures

        figdir = _figures_folder(args, report.path)
        for p in write_figures(report.path, figdir):
            print(f"wrote {p}", file=sys.stderr)
        write_text_atomic(figdir / FIGURES_OWNER, report.path.name + "\n")
    if report.failed:
        print(f"{len(report.failed)} thickness(es) failed (listed above); rerun to retry them",
              file=sys.stderr)
        return 1
    return 0
