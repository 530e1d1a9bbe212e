"""Benchmark of the designer on many actuators (not a test): planted-design recovery.

    python bench/bench_design_scaling.py [--cases 4x1 10x1 20x4 40x4] [--generations 400]
                                         [--library PATH] [--seed 1]

A case ``NxB`` is N actuators in B parallel chains from the source (``Nx1`` is the
paper's chain), thicknesses from 4.0 to 1.5 mm along each chain, physical mode (tube
lengths and the pulse, the minor-loss law). For each case a random design is drawn (the
feasible one of 200 draws whose smallest peak curvature is largest, every peak inside
the horizon), simulated, and its peaks (K_i, T_i) become the target; the designer, with
the target's default settings and the given generation budget, must find a design as
good as the planted one (Z_found <= Z_planted, every d_i near 0).

Prints per case: the variables, the time of one generation (one batched simulation of
the population) and its ratio to the first case's in this process, generations, the
generation at which the best Z came within 1 % of its final value, Z planted and found,
and the largest d_i found. Uses the shipped library when it exists.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def branched_target(n_act: int, branches: int, generations: int):
    """A physical-mode target skeleton of n_act actuators in ``branches`` parallel chains."""
    from design.targets import ResponseTarget, Target

    if branches < 1 or n_act % branches:
        raise SystemExit(f"case {n_act}x{branches}: the actuators must split evenly into the branches")
    per = n_act // branches
    feeds = tuple("source" if j == 0 else f"a{b * per + j}" for b in range(branches) for j in range(per))
    return Target(name=f"planted-{n_act}x{branches}",
                  responses=(ResponseTarget(K_max=np.full(n_act, 0.5), T_max=np.linspace(0.1, 0.8, n_act)),),
                  thickness_mm=np.tile(np.linspace(4.0, 1.5, per), branches), mode="physical",
                  topology=feeds, max_generations=generations)


def plant(problem, rng, draws: int = 200, tries: int = 20):
    """A random feasible design whose smallest peak is largest, every peak before T = 0.98."""
    from design.evaluate import evaluate

    for _ in range(tries):
        U = rng.uniform(size=(draws, problem.space.n_var))
        ev = evaluate(problem, U)
        t = ev.terms[0]
        score = np.where(ev.feasible & (t.T_at_max.max(axis=1) < 0.98), t.K_max.min(axis=1), -1.0)
        j = int(np.argmax(score))
        if score[j] > 0:
            return U[j]
    return None


def main(argv=None) -> int:
    from actuator_fe.library import default_library_path, read_library
    from design.evaluate import build_problem, evaluate
    from design.solve import analyse, settings_for, solve
    from design.targets import ResponseTarget

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=["4x1", "10x1", "20x4", "40x4"])
    ap.add_argument("--generations", type=int, default=400)
    ap.add_argument("--library", default=None)
    ap.add_argument("--seed", type=int, default=1, help="seed of the planted designs")
    args = ap.parse_args(argv)
    path = Path(args.library) if args.library else default_library_path()
    interp = read_library(path).interpolator()
    print(f"library {path}; physical mode, population 50, up to {args.generations} generations")
    print(f"{'case':>6s} {'vars':>4s} {'s/gen':>6s} {'ratio':>6s} {'gens':>5s} {'conv':>5s} "
          f"{'Z_plant':>8s} {'Z_found':>8s} {'max d':>6s} {'mean d':>6s}  stop")
    ref = None
    for case in args.cases:
        n_act, branches = (int(v) for v in case.split("x"))
        base = branched_target(n_act, branches, args.generations)
        problem = build_problem(base, interp)
        x = plant(problem, np.random.default_rng(args.seed))
        if x is None:
            print(f"{case:>6s}: no feasible planted design in 4000 draws")
            continue
        truth = analyse(problem, x).evaluation.terms[0]
        target = base.replace(responses=(ResponseTarget(K_max=truth.K_max[0], T_max=truth.T_at_max[0]),))
        p2 = build_problem(target, interp)
        Z_true = analyse(p2, x).evaluation.Z[0]
        U = np.random.default_rng(0).uniform(size=(50, p2.space.n_var))
        evaluate(p2, U)
        t0 = time.perf_counter()
        for _ in range(3):
            evaluate(p2, U)
        per_gen = (time.perf_counter() - t0) / 3
        ref = ref or per_gen
        found = solve(p2, settings_for(p2))
        o, d = found.optimisation, found.evaluation.terms[0].d[0]
        print(f"{case:>6s} {p2.space.n_var:4d} {per_gen:6.3f} {per_gen / ref:6.2f} {o.generations:5d} "
              f"{o.converged_generation:5d} {Z_true:8.4f} {found.evaluation.Z[0]:8.4f} {d.max():6.3f} "
              f"{d.mean():6.3f}  {o.stop_reason}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
