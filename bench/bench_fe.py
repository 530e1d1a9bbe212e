"""Benchmark of the FE inflation solver per mesh preset (``make bench-fe``).

For each preset: dofs, tangent assembly time per Newton iteration, one factorisation,
Newton iterations per volume step, the time of one full curve, the peak memory of the
process, and the ratio (time per Newton iteration) / (one factorisation), also against
one double-precision factorisation (``ratio64``: the solver factors in single precision
by default; ``f32/f64`` is the speed ratio of the two, measured in the same process on
one tangent). Each preset runs in its own process so that the peak memory is its own.
Not a test: it measures.

    python bench/bench_fe.py [--presets coarse library] [--thickness 2.9] [--max-dv DV]
                             [--set NAME=VALUE ...]

Each curve is solved with the library build's settings (`library_settings`: to K = 2 or
the Gent limit). ``--set`` overrides an `InflationSettings` field (a Python literal),
for A/B runs of one setting in the same spell of the machine, e.g.
``--set chord_below=None`` or ``--set gent_stop_fraction=1.0``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time


def factor_times(tagged, order: int, repeat: int = 3) -> dict:
    """Best time of one factorisation in double and in single precision (PARDISO) of one
    tangent of ``tagged`` (at a small random state), interleaved round by round."""
    from bench_assembly import small_random_state  # this folder is the script's

    from actuator_fe.assembly import MixedProblem
    from actuator_fe.linsolve import SymmetricSolver, pardiso_available
    from actuator_fe.materials import ecoflex, elite_double

    if not pardiso_available():
        return {}
    pb = MixedProblem(tagged, {"ecoflex": ecoflex(), "elite": elite_double()}, intorder=order)
    z, v = small_random_state(pb)
    K = pb.evaluate(z, 1.01 * v).matrix
    solvers = {p: SymmetricSolver("pardiso", precision=p) for p in ("double", "single")}
    best = {p: float("inf") for p in solvers}
    for s in solvers.values():
        s.factor(K)  # the analysis
    for _ in range(repeat):
        for p, s in solvers.items():
            t0 = time.perf_counter()
            s.factor(K)
            best[p] = min(best[p], time.perf_counter() - t0)
    for s in solvers.values():
        s.release()
    return best


def worker(preset: str, thickness_mm: float, max_dv: float | None, newton: str, overrides: dict) -> dict:
    from actuator_fe.build import library_settings
    from actuator_fe.constants import KAPPA_REF_PER_M, V0_M3
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.meshing import actuator_mesh
    from actuator_fe.solver import inflate

    t0 = time.perf_counter()
    tagged = actuator_mesh(thickness_mm, preset=preset, half=True)
    t_mesh = time.perf_counter() - t0
    kw = dict(newton=newton, **overrides)
    if max_dv is not None:
        kw["max_volume_change"] = max_dv
    # the library build's settings: the curve timed is the library's curve
    settings = library_settings(**kw)
    r = inflate(tagged, {"ecoflex": ecoflex(), "elite": elite_double()}, settings)
    tm = r.timings
    peak_MB = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # the curve's, before the next
    speeds = factor_times(tagged, settings.quadrature_order)
    its = max(tm["newton_iterations"], 1)
    steps = max(len(r.volume_change_m3) - 1, 1)
    factor = tm["factor_s"] / max(tm["n_factor"], 1)
    tangent = tm["tangent_assembly_s"] / max(tm["n_tangent_assembly"], 1)
    residual = ((tm["assembly_s"] - tm["tangent_assembly_s"])
                / max(tm["n_assembly"] - tm["n_tangent_assembly"], 1))
    per_it = (tm["assembly_s"] + tm["factor_s"] + tm["solve_s"]) / its
    return dict(preset=preset, thickness_mm=thickness_mm, dofs=r.n_dofs, elements=int(tagged.mesh.nelements),
                mesh_s=t_mesh, tangent_assembly_s=tangent, residual_assembly_s=residual, factor_s=factor,
                solve_s=tm["solve_s"] / max(tm["n_solve"], 1), steps=steps, its_per_step=its / steps,
                factors_per_step=tm["n_factor"] / steps, chord_its=tm.get("n_chord_iterations", 0),
                corrections=tm.get("n_inertia_corrections", 0), curve_s=r.wall_time_s, per_iteration_s=per_it,
                ratio=per_it / factor,
                # against one double-precision factorisation of the same matrix (the curve's
                # mean factorisation scaled by the in-process double/used speed ratio)
                ratio_double=per_it / (factor * speeds["double"] / speeds[settings.factor_precision])
                if speeds and tm["linear_solver"] == "pardiso" else per_it / factor,
                single_over_double=speeds["single"] / speeds["double"] if speeds else float("nan"),
                full_newton_ratio=(tangent + factor + tm["solve_s"] / max(tm["n_solve"], 1)) / factor,
                peak_MB=peak_MB,
                stop=r.stop_reason, dV_end=float(r.volume_change_m3[-1] / V0_M3),
                K_end=float(r.curvature_per_m[-1] / KAPPA_REF_PER_M), solver=tm["linear_solver"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["coarse", "library"])
    ap.add_argument("--thickness", type=float, default=2.9, help="top-layer thickness [mm]")
    ap.add_argument("--max-dv", type=float, default=None, help="largest dv/v0 (default: the solver's)")
    ap.add_argument("--newton", default="full", choices=["full", "modified"])
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override an InflationSettings field (Python literal); repeatable")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    from actuator_fe.solver import parse_overrides
    try:
        overrides = parse_overrides(args.set)
    except ValueError as exc:
        ap.error(f"--set: {exc}")
    if args.worker:
        print(json.dumps(worker(args.presets[0], args.thickness, args.max_dv, args.newton, overrides)))
        return 0
    rows = []
    for preset in args.presets:
        cmd = [sys.executable, os.path.abspath(__file__), "--worker", "--presets", preset,
               "--thickness", str(args.thickness), "--newton", args.newton]
        cmd += [f"--set={item}" for item in args.set]
        if args.max_dv is not None:
            cmd += ["--max-dv", str(args.max_dv)]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            print(f"{preset}: failed\n{out.stderr[-2000:]}", file=sys.stderr)
            continue
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(f"{preset}: done in {rows[-1]['curve_s']:.1f} s", file=sys.stderr)
    cols = [("preset", "{:>8}"), ("dofs", "{:>7d}"), ("tangent_assembly_s", "{:>8.3f}"),
            ("residual_assembly_s", "{:>8.3f}"), ("factor_s", "{:>7.3f}"), ("solve_s", "{:>7.3f}"),
            ("steps", "{:>5d}"), ("its_per_step", "{:>6.2f}"), ("factors_per_step", "{:>6.2f}"),
            ("chord_its", "{:>5d}"), ("corrections", "{:>5d}"),
            ("curve_s", "{:>7.1f}"), ("peak_MB", "{:>7.0f}"), ("ratio", "{:>6.2f}"),
            ("ratio_double", "{:>6.2f}"), ("single_over_double", "{:>6.2f}"),
            ("full_newton_ratio", "{:>6.2f}"), ("stop", "{:>18}"), ("dV_end", "{:>6.2f}"), ("K_end", "{:>6.3f}")]
    heads = ["preset", "dofs", "asm_K[s]", "asm_R[s]", "fact[s]", "solve[s]", "steps", "it/st", "fa/st", "chord",
             "corr",
             "curve[s]", "peak[MB]", "ratio", "ratio64", "f32/f64", "fullN", "stop", "dV_end", "K_end"]
    print(f"FE benchmark, t = {args.thickness} mm, half model, Newton '{args.newton}', "
          f"settings {overrides or 'default'}, "
          f"{os.cpu_count()} CPUs; ratio = (time per Newton iteration) / (one factorisation); ratio64: "
          f"the same against one double-precision factorisation; f32/f64: single- over double-precision "
          f"factorisation time of one tangent, in process")
    print(" ".join(f"{h:>{len(fmt.format(rows[0][c]) if rows else h)}}" for h, (c, fmt) in zip(heads, cols)))
    for row in rows:
        print(" ".join(fmt.format(row[c]) for c, fmt in cols))
    return 0


if __name__ == "__main__":
    sys.exit(main())
