"""`python -m actuator_fe meshes`: regenerate the committed meshes, or build others.

Without ``--thickness`` it rebuilds every mesh of `actuator_fe.meshing.COMMITTED_MESHES`
into ``--out`` (``make meshes`` writes them to ``meshes/``). With ``--thickness`` it
builds actuator meshes for those thicknesses [mm] with ``--preset``.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from actuator_fe.cli_base import UsageError, writable_folder

HELP = "build gmsh meshes: the committed test meshes (default) or actuators for given thicknesses"


def add_arguments(parser) -> None:
    from actuator_fe.mesh_presets import PRESETS

    parser.add_argument("--out", required=True, help="output folder for the .msh/.json files")
    parser.add_argument("--thickness", type=float, nargs="+", metavar="MM",
                        help="top-layer thicknesses [mm] in [1.5, 4.0]; default: the committed set")
    parser.add_argument("--preset", default="coarse", help=f"mesh preset for --thickness: {', '.join(PRESETS)} (default: coarse)")
    parser.add_argument("--full", action="store_true", help="full model instead of the half model y >= 0")


def _specs(args):
    from actuator_fe.mesh_presets import PRESETS
    from actuator_fe.meshing import COMMITTED_MESHES, _actuator_spec

    if args.thickness is None:
        if args.preset != "coarse" or args.full:
            raise UsageError("--preset and --full apply only with --thickness")
        return list(COMMITTED_MESHES)
    if args.preset not in PRESETS:
        raise UsageError(f"--preset must be one of {', '.join(PRESETS)} (got {args.preset!r})")
    for t in args.thickness:
        if not (math.isfinite(t) and 1.5 <= t <= 4.0):
            raise UsageError(f"--thickness must be in [1.5, 4.0] mm (got {t:g})")
    specs = [_actuator_spec(t, not args.full, args.preset) for t in args.thickness]
    names = [spec.name for spec in specs]
    for name in names:
        if names.count(name) > 1:  # the file names give t to 3 decimals
            same = [f"{t:.10g}" for t, n in zip(args.thickness, names) if n == name]
            raise UsageError(f"--thickness {' and '.join(same)} mm would both be written to {name}.msh")
    return specs


def run(args) -> int:
    specs = _specs(args)
    writable_folder(args.out, "--out")
    for spec in specs:
        t0 = time.perf_counter()
        tagged = spec.build(path=Path(args.out) / f"{spec.name}.msh")
        m = tagged.mesh
        print(f"{spec.name}: {m.p.shape[1]} nodes, {m.t.shape[1]} tetrahedra, "
              f"{time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0
