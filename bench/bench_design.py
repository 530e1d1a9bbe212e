"""Benchmark of the designer (not a test): fig5a and fig5e, wall time and quality.

    python bench/bench_design.py [--library PATH] [--seeds 1 2 3] [--maps log linear] [--modes paper physical]
                                 [--targets fig5a fig5e] [--population 50] [--tau-weight W]

Prints, per run: target, xi map, seed, wall time (total and to convergence), generations
(total and to convergence), evaluations, final Z and every d_i. Uses the shipped library
(library/actuators.h5) when it exists, otherwise a synthetic one written to a temporary
folder (and says so: synthetic numbers are not the paper's physics). Targets of issue 5:
fig5a converged within 10 s on 2 cores; every d_i <= 0.05 on the shipped library. The
paper reports convergence after 80 (fig5a) and 60 (fig5e) iterations. ``sum_d`` is the sum
of the d_i: with ``--tau-weight 0`` the run minimises it alone, and a minimum above
n_act x 0.05 shows that no design of that target has every d_i <= 0.05.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

PAPER_ITERATIONS = {"fig5a": 80, "fig5e": 60}
#: The paper's published designs (main text): tube lengths [cm], p_input [kPa], t_input [s].
PAPER_DESIGNS = {"fig5a": ([78.6, 10.0, 43.7, 122.4], 102.7, 3.4),
                 "fig5e": ([3.5, 3.0, 14.8, 43.0], 23.3, 5.8)}


def main(argv=None) -> int:
    from actuator_fe.library import default_library_path, file_sha256, read_library, write_synthetic_library
    from design.evaluate import build_problem
    from design.solve import settings_for, solve
    from design.targets import load_target

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--library")
    ap.add_argument("--targets", nargs="*", default=["fig5a", "fig5e"])
    ap.add_argument("--maps", nargs="+", default=None, help="xi maps to run (default: the target's)")
    ap.add_argument("--modes", nargs="+", default=None, choices=["paper", "physical"],
                    help="design modes to run (default: the target's)")
    ap.add_argument("--seeds", nargs="+", type=int, default=None, help="default: the target's seed")
    ap.add_argument("--population", type=int, default=None)
    ap.add_argument("--max-generations", type=int, default=None)
    ap.add_argument("--restarts", type=int, default=None)
    ap.add_argument("--reynolds-limit", type=float, default=None,
                    help="the targets' constraint on every tube's peak Reynolds number (e.g. 2300)")
    ap.add_argument("--tau-weight", type=float, default=None,
                    help="w in Z = sum(d_i + w tau_i) of every run (default: the target's, the paper's 0.25)")
    from network.tube_laws import PHYSICAL_LAWS

    ap.add_argument("--tube-law", default=None, choices=PHYSICAL_LAWS,
                    help="physical tube law of every run and of the paper's designs (default: the target's)")
    ap.add_argument("--recovery", type=int, default=0, metavar="N",
                    help="also N recovery runs: a random feasible design of fig5a's four actuators "
                         "is simulated, its peaks become the target, and the designer must find it")
    args = ap.parse_args(argv)

    tmp = None
    if args.library:
        path, kind = Path(args.library), "given"
    elif default_library_path().is_file():
        path, kind = default_library_path(), "shipped"
    else:
        tmp = tempfile.TemporaryDirectory()
        path = write_synthetic_library(Path(tmp.name) / "synthetic.h5")
        kind = "SYNTHETIC (library/actuators.h5 does not exist yet)"
    lib = read_library(path)
    interp = lib.interpolator()
    print(f"library: {path} [{kind}] sha256 {file_sha256(path)[:12]}")
    try:
        print(f"load average at start: {' '.join(f'{v:.2f}' for v in __import__('os').getloadavg())} "
              f"on {__import__('os').cpu_count()} cores")
    except OSError:
        pass
    print("wall_s/cpu_s: whole run; conv_*: up to the first generation within 1 % of the final Z")
    print(f"{'target':7s} {'mode/map':8s} {'seed':>4s} {'wall_s':>7s} {'cpu_s':>6s} {'conv_wall':>9s} "
          f"{'conv_cpu':>8s} {'gens':>5s} {'conv_g':>6s} {'paper':>5s} {'evals':>6s} {'Z':>8s} {'sum_d':>6s} {'max_Re':>6s}  d_i")
    rows = []
    for name in args.targets:
        base = load_target(name)
        for mode, xi_map in [(m, x) for m in (args.modes or [base.mode]) for x in (args.maps or [base.xi_map])]:
            for seed in (args.seeds or [base.seed]):
                changes = {"xi_map": xi_map, "seed": seed, "mode": mode}
                if args.tube_law:
                    changes["tube_law"] = args.tube_law
                if args.population:
                    changes["population"] = args.population
                if args.max_generations:
                    changes["max_generations"] = args.max_generations
                if args.restarts is not None:
                    changes["restarts"] = args.restarts
                if args.reynolds_limit is not None:
                    changes["reynolds_limit"] = args.reynolds_limit
                if args.tau_weight is not None:
                    changes["tau_weight"] = args.tau_weight
                problem = build_problem(base.replace(**changes), interp)
                t0 = time.perf_counter()
                d = solve(problem, settings_for(problem))
                wall = time.perf_counter() - t0
                o = d.optimisation
                di = d.evaluation.terms[0].d[0]
                max_re = float(np.max(d.evaluation.peak_reynolds[0]))
                label = f"{mode[:4]}/{xi_map[:3]}"
                rows.append((name, label, seed, wall, o, d.evaluation.Z[0], di))
                print(f"{name:7s} {label:8s} {seed:4d} {wall:7.1f} {o.cpu_s:6.1f} {o.converged_wall_s:9.1f} "
                      f"{o.converged_cpu_s:8.1f} {o.generations:5d} {o.converged_generation:6d} {PAPER_ITERATIONS.get(name, 0):5d} "
                      f"{o.evaluations:6d} {d.evaluation.Z[0]:8.4f} {di.sum():6.4f} {max_re:6.0f}  "
                      + " ".join(f"{v:.3f}" for v in di), flush=True)
    if len(rows) > 1:
        print("\nmeans over seeds:")
        keys = sorted({(r[0], r[1]) for r in rows})
        for name, label in keys:
            sel = [r for r in rows if r[0] == name and r[1] == label]
            print(f"  {name:7s} {label:8s}: Z = {np.mean([r[5] for r in sel]):.4f} "
                  f"(min {np.min([r[5] for r in sel]):.4f}, max {np.max([r[5] for r in sel]):.4f}), "
                  f"generations to converge {np.mean([r[4].converged_generation for r in sel]):.0f}, "
                  f"wall to converge {np.mean([r[4].converged_wall_s for r in sel]):.1f} s "
                  f"(CPU {np.mean([r[4].converged_cpu_s for r in sel]):.1f} s), "
                  f"max d_i {np.max([r[6].max() for r in sel]):.3f}")
    _paper_designs(interp, args.targets, args.tube_law, args.tau_weight)
    if args.recovery:
        _recovery(interp, args)
    if tmp is not None:
        tmp.cleanup()
    return 0


def _paper_designs(interp, names, tube_law=None, tau_weight=None):
    """Z of the paper's own designs on this library (lengths with the target's physical
    tube law, or ``tube_law``; the target's w, or ``tau_weight``)."""
    from actuator_fe.constants import G_PA
    from design.evaluate import build_problem
    from design.solve import analyse
    from design.targets import load_target
    from network.fluid import T_MAX_S

    rows = [n for n in names if n in PAPER_DESIGNS]
    if not rows:
        return
    print(f"\nthe paper's published designs simulated on this library ({tube_law or 'the target law'}):")
    for name in rows:
        L_cm, p_kPa, t_s = PAPER_DESIGNS[name]
        target = load_target(name)
        w = target.tau_weight if tau_weight is None else tau_weight
        problem = build_problem(target.replace(mode="physical", tube_law=tube_law or target.tube_law,
                                               tau_weight=w), interp)
        x = problem.space.to_unit({"length_cm": [L_cm], "P_input": [[p_kPa * 1e3 / G_PA]],
                                   "T_input": [[t_s / T_MAX_S]]})[0]
        d = analyse(problem, x)
        ev = d.evaluation
        msg = "" if ev.feasible[0] else f"  ({ev.messages[0]})"
        re = ev.peak_reynolds[0]
        print(f"  {name}: L = {L_cm} cm, {p_kPa} kPa for {t_s} s: Z = {ev.Z[0]:.4f} (w = {w:g}), sum d_i = {ev.terms[0].d[0].sum():.4f}, d_i = "
              + " ".join(f"{v:.3f}" for v in ev.terms[0].d[0]) + ", peak Re " + " ".join(f"{v:.0f}" for v in re)
              + msg)


def _recovery(interp, args):
    """Random reachable targets: can the designer get every d_i <= 0.05 when it is possible?"""
    from design.evaluate import build_problem, evaluate
    from design.solve import analyse, settings_for, solve
    from design.targets import ResponseTarget, load_target

    base = load_target("fig5a")
    for key in ("population", "restarts", "tau_weight", "reynolds_limit", "tube_law"):
        if getattr(args, key) is not None:  # the runs' settings, so one report has one problem
            base = base.replace(**{key: getattr(args, key)})
    problem = build_problem(base, interp)
    rng = np.random.default_rng(2024)
    print("\nrecovery runs (random feasible designs of fig5a's actuators; Z_true = its own Z):")
    print(f"{'run':>3s} {'Z_true':>8s} {'Z_found':>8s} {'gens':>5s} {'cpu_s':>6s}  d_i (found)")
    done = 0
    while done < args.recovery:
        # Draw where responses tend to be feasible: the slowest 30 % of the log-xi range
        # and the lowest 12 % of the pressure range; keep designs where every actuator
        # moves (K > 0.05) and peaks inside the horizon.
        U = rng.uniform(size=(400, problem.space.n_var)) * np.r_[np.full(4, 0.3), 0.12, 1.0]
        ev = evaluate(problem, U)
        t = ev.terms[0]
        good = (ev.feasible & np.all(t.K_max > 0.05, axis=1) & np.all(t.T_at_max > 0.02, axis=1)
                & np.all(t.T_at_max < 0.95, axis=1))
        for j in np.nonzero(good)[0]:
            if done >= args.recovery:
                break
            x = U[j]
            truth = analyse(problem, x).evaluation.terms[0]
            target = base.replace(name="recovery", seed=base.seed + done,
                                  responses=(ResponseTarget(K_max=truth.K_max[0], T_max=truth.T_at_max[0]),))
            p2 = build_problem(target, interp)
            Z_true = analyse(p2, x).evaluation.Z[0]
            d = solve(p2, settings_for(p2))
            print(f"{done + 1:3d} {Z_true:8.4f} {d.evaluation.Z[0]:8.4f} {d.optimisation.generations:5d} "
                  f"{d.optimisation.cpu_s:6.1f}  " + " ".join(f"{v:.3f}" for v in d.evaluation.terms[0].d[0]),
                  flush=True)
            done += 1


if __name__ == "__main__":
    sys.exit(main())
