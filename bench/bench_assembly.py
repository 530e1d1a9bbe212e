"""Benchmark of one residual and one tangent evaluation (``make bench-assembly``).

On the actuator at t = 2.9 mm, per mesh preset, at a small random state: the compiled
path (fused residual and tangent kernels, target-sorted scatter in parallel chunks)
against references run in the same process, so the printed ratios hold on a noisy
machine: the numpy residual path (``fused_kernels = False`` for the residual), the
tangent with the previous fused kernel (the 3x3x3x3 tangent formed at every point,
`bench/tangent_reference.py`) in place of the closed-form contraction, and the same
scatter in one sequential chunk. ``K_kept`` is the tangent as the Newton iteration
forms it, from the point data that the line search's residual evaluation kept
(`MixedProblem.with_tangent`), against ``K``, a whole evaluation of the state again;
``cav6``/``cav10`` are the cavity's load-stiffness kernel on each facet's own six
functions (the package's) and on all ten of its element's (the reference). Each timing
is the best of ``--repeat`` rounds, the candidates interleaved. The last columns
estimate the ratio of ``make bench-fe``, (time per full Newton iteration) / (one
factorisation), as (tangent + residual + factorisation + solve) / factorisation at this
state (a full Newton iteration forms one tangent and evaluates at least one residual),
with the tangent from the kept point data, re-evaluated, and re-evaluated with the
reference kernel; the factorisation and solve in the solver's default precision
(single-precision factors since the seventeenth session). Not a test: it measures.

    python bench/bench_assembly.py [--presets coarse library] [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np


def _best(fns: dict, repeat: int, inner: int = 3) -> dict:
    """Best time per call of each of ``fns`` (name -> (setup, call)), the candidates
    interleaved round by round so that a slow spell of the machine hits them all."""
    for setup, f in fns.values():
        setup()
        f()  # compile and warm up
    best = {name: np.inf for name in fns}
    for _ in range(repeat):
        for name, (setup, f) in fns.items():
            setup()
            t0 = time.perf_counter()
            for _ in range(inner):
                f()
            best[name] = min(best[name], (time.perf_counter() - t0) / inner)
    return best


def small_random_state(pb):
    """A small random state of ``pb`` (seeded) and its cavity volume: the state every
    assembly and factorisation benchmark here times."""
    rng = np.random.default_rng(0)
    z = pb.zero_state()
    z[:pb.n_u] = 2e-6 * rng.standard_normal(pb.n_u)
    z[pb.n_u:pb.pc_index] = 1e3 * rng.standard_normal(pb.n_p)
    z[pb.pc_index] = 1e3
    return z, pb.cavity_volume(z)


def measure(preset: str, thickness_mm: float, repeat: int) -> dict:
    from tangent_reference import tensor_tangent

    import actuator_fe.assembly as assembly
    from actuator_fe.assembly import MixedProblem
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.meshing import actuator_mesh

    from actuator_fe.solver import InflationSettings

    tagged = actuator_mesh(thickness_mm, preset=preset, half=True)
    order = InflationSettings().quadrature_order  # the solver's default, as in a library build
    pb = MixedProblem(tagged, {"ecoflex": ecoflex(), "elite": elite_double()}, intorder=order)
    z, v = small_random_state(pb)
    out = dict(preset=preset, dofs=pb.n_free, nnz=pb.pattern.nnz, order=order)
    pattern = pb.pattern
    chunked = pattern._bounds
    one_chunk = [np.array([0, k.size], dtype=np.int64) for k in pattern._keep]
    closed_form = assembly.mixed_tangent

    def config(fused=True, bounds=chunked, kernel=closed_form):
        def setup():
            pb.fused_kernels = fused
            pattern._bounds = bounds
            assembly.mixed_tangent = kernel
        return setup

    kept = {}

    def keep_residual():  # a line-search evaluation, whose point data the tangent reuses
        config()()
        kept["ev"] = pb.evaluate(z, v, tangent=False)

    # the cavity terms with all ten functions of each facet's element (the reference)
    # against the facet's own six (the package's)
    from actuator_fe.assembly import element_functions_on_facets
    from actuator_fe.kernels import cavity_terms
    _, values10, grads10, nodes10 = element_functions_on_facets(pb.mesh, np.asarray(tagged.boundary("cavity")))
    U = pb.nodal_displacement(z)
    cav6 = pb._cavity_args(U)
    cav10 = (values10, grads10, np.transpose(U[nodes10], (0, 2, 1))) + cav6[3:]
    pairs10, pairs6 = np.triu_indices(30), pb.cav_pairs
    try:
        out.update(_best(dict(
            residual_s=(config(), lambda: pb.evaluate(z, v, tangent=False)),
            residual_numpy_s=(config(fused=False), lambda: pb.evaluate(z, v, tangent=False)),
            tangent_s=(config(), lambda: pb.evaluate(z, v, tangent=True)),
            completion_s=(keep_residual, lambda: pb.with_tangent(kept["ev"], z, v)),
            cavity6_s=(config(), lambda: cavity_terms(*cav6, order=2, pairs=pairs6, scale=-1e3)),
            cavity10_s=(config(), lambda: cavity_terms(*cav10, order=2, pairs=pairs10, scale=-1e3)),
            tangent_tensor_s=(config(kernel=tensor_tangent), lambda: pb.evaluate(z, v, tangent=True)),
            tangent_one_chunk_s=(config(bounds=one_chunk), lambda: pb.evaluate(z, v, tangent=True)),
        ), repeat))
    finally:
        config()()
    # one factorisation and one solve of this matrix, for the per-iteration estimate, in
    # the solver's default precision (single-precision factors, a solve refined once)
    from actuator_fe.linsolve import SymmetricSolver
    ev = pb.evaluate(z, v, tangent=True)
    solver = SymmetricSolver("auto", precision=InflationSettings().factor_precision)
    out.update(_best(dict(factor_s=(lambda: None, lambda: solver.factor(ev.matrix)),
                          solve_s=(lambda: None, lambda: solver.solve(ev.residual))), max(repeat // 2, 1), inner=1))
    solver.release()
    return out


def iteration(r: dict, tangent_s: float) -> float:
    """Estimated (time per full Newton iteration) / (one factorisation)."""
    return (tangent_s + r["residual_s"] + r["factor_s"] + r["solve_s"]) / r["factor_s"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["coarse", "library"])
    ap.add_argument("--thickness", type=float, default=2.9, help="top-layer thickness [mm]")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"assembly benchmark, t = {args.thickness} mm, half model, {os.cpu_count()} CPUs, "
          f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'default')}; best of {args.repeat}; "
          f"quadrature order: the solver's default")
    print(f"{'preset':>8} {'dofs':>7} {'nnz':>8} {'R[s]':>7} {'R_numpy[s]':>10} {'ratio':>6} "
          f"{'K[s]':>7} {'K_kept[s]':>9} {'ratio':>6} {'K_tensor[s]':>11} {'ratio':>6} {'K_1chunk[s]':>11} "
          f"{'ratio':>6} {'cav6[s]':>7} {'cav10[s]':>8} {'ratio':>6} {'fact[s]':>7} "
          f"{'it/fact':>7} {'re-eval':>7} {'tensor':>7}")
    for preset in args.presets:
        r = measure(preset, args.thickness, args.repeat)
        print(f"{preset:>8} {r['dofs']:>7d} {r['nnz']:>8d} {r['residual_s']:>7.4f} {r['residual_numpy_s']:>10.4f} "
              f"{r['residual_s'] / r['residual_numpy_s']:>6.2f} {r['tangent_s']:>7.4f} "
              f"{r['completion_s']:>9.4f} {r['completion_s'] / r['tangent_s']:>6.2f} "
              f"{r['tangent_tensor_s']:>11.4f} {r['tangent_s'] / r['tangent_tensor_s']:>6.2f} "
              f"{r['tangent_one_chunk_s']:>11.4f} {r['tangent_s'] / r['tangent_one_chunk_s']:>6.2f} "
              f"{r['cavity6_s']:>7.4f} {r['cavity10_s']:>8.4f} {r['cavity6_s'] / r['cavity10_s']:>6.2f} "
              f"{r['factor_s']:>7.4f} {iteration(r, r['completion_s']):>7.2f} {iteration(r, r['tangent_s']):>7.2f} "
              f"{iteration(r, r['tangent_tensor_s']):>7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
