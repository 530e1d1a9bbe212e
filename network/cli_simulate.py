"""``python -m network simulate SYSTEM.toml --out DIR``: one system's response.

Writes ``DIR/response.json`` (inputs echoed, library path and SHA-256, summary per
actuator and per tube), ``DIR/timeseries.csv`` (every quantity over time, units in the
column names) and ``DIR/response.png`` (Fig. 3 style). Exit status 0 on success, 1 when
the integration stopped (the system left the library's range or the solver failed;
results up to that point are still written), 2 for bad input.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from actuator_fe.atomic import atomic_outputs
from actuator_fe.cli_base import UsageError, writable_folder
from actuator_fe.plain import plain
from actuator_fe.constants import G_PA, KAPPA_REF_PER_M

HELP = "simulate one network system (TOML) and write its response to --out DIR"


def add_arguments(parser):
    parser.add_argument("system", help="system TOML file (format: docs/system-format.md)")
    parser.add_argument("--out", help="output folder (created; default: out/<the system's name> in the "
                                      "current folder)")
    parser.add_argument("--library", help="actuator library .h5 (overrides the system file's)")
    parser.add_argument("--method", default="LSODA", choices=("LSODA", "BDF", "Radau", "fast"),
                        help="integrator: scipy solve_ivp method (reference) or the compiled "
                             "batched path 'fast' (default LSODA)")
    parser.add_argument("--rtol", type=float, default=None,
                        help="relative tolerance (default 1e-8 reference, 1e-5 fast); atol = 1e-3 rtol")
    parser.add_argument("--inertia", action="store_true",
                        help="inertial tube law of Eq. S13 (reference methods only)")
    parser.add_argument("--threshold", type=float, default=None,
                        help="normalised curvature K for the time-above summary [-]")


def run(args) -> int:
    from actuator_fe.library import default_library_path, file_sha256, read_library

    from .response import tube_report
    from .system import load_system, resolve_library_path

    system = load_system(args.system, resolve_library=not args.library)  # --library overrides the file's
    if args.library:
        if not Path(args.library).expanduser().exists():  # a folder: read_library says so
            raise UsageError(f"--library {args.library} does not exist.")
        library_path = resolve_library_path(args.library, None)
    else:
        library_path = system.library or default_library_path()
        if system.library is not None and Path(library_path).is_dir():
            raise UsageError(f"{args.system}: `library` {library_path} is a folder, not a library file.")
        if not Path(library_path).is_file():
            raise UsageError(f"no library: the system file names none and the default "
                             f"{library_path} does not exist (build it with `make library`).")
    if args.rtol is not None and not (math.isfinite(args.rtol) and 0 < args.rtol < 1):
        raise UsageError(f"--rtol must be in (0, 1), got {args.rtol}.")
    inertia = bool(args.inertia or system.inertia)
    if inertia and args.method == "fast":
        raise UsageError("--inertia needs a reference method (LSODA, BDF or Radau).")
    if inertia and np.any(~np.isfinite(system.tube_radius_m)):
        raise UsageError("the inertial tube law needs `radius_mm` on every tube.")
    if args.threshold is not None and not (math.isfinite(args.threshold) and args.threshold > 0):
        raise UsageError(f"--threshold must be a finite curvature K > 0, got {args.threshold}.")
    if args.rtol is None:
        args.rtol = 1e-5 if args.method == "fast" else 1e-8
    library = read_library(library_path)
    interp = library.interpolator()
    curves = _curves(interp, system, args.system)
    out = writable_folder(default_out(system.name, args.system) if args.out is None else args.out,
                          "--out")  # after every input check, before the work
    xi0, beta = system.coefficients()
    response = _simulate(system, curves, (xi0, beta), args.method, args.rtol, inertia)

    report = tube_report(response, system.tube_radius_m, xi0, fluid=system.fluid)
    summary = response.summary(args.threshold)
    csv_path, png_path, json_path = out / "timeseries.csv", out / "response.png", out / "response.json"
    result = _result(system, args, library_path, file_sha256(library_path), response,
                     summary, report, xi0, beta, inertia)
    result["files"] = {"timeseries": csv_path.name, "figure": png_path.name}
    # all three written to temporary files first, renamed together at the end with
    # Ctrl-C and SIGTERM held back: a failure or an interruption leaves the previous run's
    # set (or none) or the whole new one, never a mix of two runs
    with atomic_outputs(csv_path, png_path, json_path) as (csv_tmp, png_tmp, json_tmp):
        _write_csv(csv_tmp, response, report)
        _write_png(png_tmp, response, system.name)
        json_tmp.write_text(json.dumps(plain(result, nonfinite_to_none=True), indent=2, allow_nan=False)
                            + "\n")
    for a in result["actuators"]:
        print(f"{a['name']}: kappa_max = {a['kappa_max_per_m']:.4g} 1/m "
              f"(K = {a['K_max']:.4g}) at t = {a['t_at_max_s']:.4g} s")
    for t in result["tubes"]:
        flag = "" if t["laminar"] else f"  Re > 2300 for {t['time_above_Re_2300_s']:.3g} s"
        print(f"{t['name']}: max Re = {_g(t['max_reynolds'], '.4g')}, eps*xi = {_g(t['eps_xi'], '.3g')}{flag}")
    print(f"wrote {json_path}, {csv_path}, {png_path}")
    if not response.ok:
        print(f"simulation stopped: {response.message}", file=sys.stderr)
        return 1
    return 0


def default_out(name: str, path) -> Path:
    """``out/<name>``, the system's name made a folder name (the file's stem where nothing
    of the name is left)."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("._")
    return Path("out") / (safe or Path(path).stem)


def _g(x, spec):
    """``x`` formatted, or "n/a" where it is not known (no radius: no Reynolds number)."""
    return "n/a" if x is None else format(x, spec)


def _curves(interp, system, path):
    from actuator_fe.interpolation import LibraryRangeError
    try:
        return interp.curves(system.thickness_m)
    except LibraryRangeError as exc:
        bad = [n for n, t in zip(system.topology.actuators, system.thickness_m)
               if not np.all(np.isfinite(t))] or list(system.topology.actuators)
        lo, hi = interp.thickness_range_m
        outside = [f"{n} ({t * 1e3:g} mm)" for n, t in zip(system.topology.actuators, system.thickness_m)
                   if not lo - 1e-12 <= t <= hi + 1e-12]
        if not outside:
            raise UsageError(f"{path}: actuator(s) {bad}: {exc}") from None
        raise UsageError(f"{path}: actuator thickness outside the library's range [{lo * 1e3:g}, {hi * 1e3:g}] mm: "
                         f"{', '.join(outside)}") from None


def _simulate(system, curves, coefficients, method, rtol, inertia):
    kwargs = dict(topology=system.topology, coefficients=coefficients,
                  tube_radius_m=system.tube_radius_m if inertia else None,
                  schedule=system.schedule, t_end=system.t_end, n_out=system.n_out,
                  fluid=system.fluid, t_max_s=system.t_max_s)
    if method == "fast":
        from .batch import simulate_batch
        kwargs.pop("tube_radius_m")
        batch = simulate_batch(curves, **kwargs, rtol=rtol, atol=rtol * 1e-3)
        return batch.system(0)
    from .reference import solve_reference
    return solve_reference(curves, **kwargs, method=method, rtol=rtol, atol=rtol * 1e-3,
                           inertia=inertia)


def _write_csv(path, response, report):
    names, tubes = response.actuator_names, response.tube_names
    columns = {"t_s": response.t_s, "T": response.T, "p_in_kPa": response.p_in_Pa / 1e3,
               "P_in": response.P_in}
    for j, n in enumerate(names):
        columns[f"dV_{n}"] = response.dV[:, j]
        columns[f"dv_{n}_mm3"] = response.dv_m3[:, j] * 1e9
        columns[f"P_{n}"] = response.P[:, j]
        columns[f"p_{n}_kPa"] = response.p_Pa[:, j] / 1e3
        columns[f"K_{n}"] = response.K[:, j]
        columns[f"kappa_{n}_per_m"] = response.kappa_per_m[:, j]
    for e, n in enumerate(tubes):
        columns[f"Q_{n}"] = response.Q[:, e]
        columns[f"q_{n}_mL_per_s"] = response.q_m3_s[:, e] * 1e6
        columns[f"Re_{n}"] = report["reynolds"][:, e]
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for row in zip(*columns.values()):
            writer.writerow([f"{v:.10g}" for v in row])


def _write_png(path, response, title):
    """response.png (``path`` may be a temporary name: the format is PNG whatever it is)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plot_response import plot_response
    axes = plot_response(response, title=title)
    axes[0].figure.savefig(path, format="png", dpi=120)
    plt.close(axes[0].figure)


def _finite(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _result(system, args, library_path, sha, response, summary, report, xi0, beta, inertia):
    top = system.topology
    sched = system.schedule
    pieces = [{"start_s": a * system.t_max_s, "end_s": b * system.t_max_s,
               "pressure_kPa": level * G_PA / 1e3, "P": level, "T_start": a, "T_end": b}
              for a, b, level in sched.intervals(0, system.t_end)]
    actuators = []
    for j, name in enumerate(top.actuators):
        entry = {"name": name, "thickness_mm": system.thickness_m[j] * 1e3,
                 "K_max": _finite(summary.K_max[j]),
                 "kappa_max_per_m": _finite(summary.K_max[j] * KAPPA_REF_PER_M),
                 "T_at_max": _finite(summary.T_at_max[j]),
                 "t_at_max_s": _finite(summary.T_at_max[j] * system.t_max_s),
                 "dV_max_reached": _finite(np.nanmax(response.dV[:, j])),
                 "p_max_kPa": _finite(np.nanmax(response.p_Pa[:, j]) / 1e3)}
        if summary.time_above is not None:
            entry["threshold_K"] = args.threshold
            entry["T_above_threshold"] = _finite(summary.time_above[j])
            entry["t_above_threshold_s"] = _finite(summary.time_above[j] * system.t_max_s)
        actuators.append(entry)
    tubes = []
    for e, name in enumerate(top.tube_names):
        a, b = top.tubes[e]
        tubes.append({"name": name, "from": a, "to": b, "law": system.tube_law[e],
                      "length_cm": _finite(system.tube_length_m[e] * 1e2),
                      "radius_mm": _finite(system.tube_radius_m[e] * 1e3),
                      "xi_zero_flow": float(xi0[e]), "beta": float(beta[e]),
                      "max_flow_mL_per_s": _finite(report["max_flow_m3_s"][e] * 1e6),
                      "max_reynolds": _finite(report["max_reynolds"][e]),
                      "laminar": bool(report["laminar"][e]),
                      "time_above_Re_2300_s": float(report["time_above_laminar_limit_s"][e]),
                      "eps": _finite(report["eps"][e]), "eps_xi": _finite(report["eps_xi"][e])})
    return {
        "system": str(Path(args.system).resolve()), "name": system.name,
        "library": {"path": str(Path(library_path).resolve()), "sha256": sha},
        "inputs": system.source,
        "input_schedule": pieces,
        "model": {"t_max_s": system.t_max_s, "t_end_s": system.t_end * system.t_max_s,
                  "n_out": system.n_out, "method": args.method,
                  "rtol": args.rtol, "inertia": inertia,
                  "fluid": {"viscosity_Pa_s": system.fluid.viscosity_Pa_s,
                            "density_kg_m3": system.fluid.density_kg_m3},
                  "tube_laws": list(system.tube_law)},
        "ok": bool(response.ok), "message": response.message, "solver_stats": response.stats,
        "actuators": actuators, "tubes": tubes,
    }


