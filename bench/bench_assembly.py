"""Benchmark of one residual and one tangent evaluation (``make bench-assembly``).

On the actuator at t = 2.9 mm, per mesh preset, at a small random state: the compiled
path (fused residual and tangent kernels, target-sorted scatter in parallel chunks)
against references run in the same process, so the printed ratios hold on a noisy
machine: the numpy residual path (``fused_kernels = False`` for the residual), and the
same scatter in one sequential chunk. Each timing is the best of ``--repeat`` rounds.
Not a test: it measures.

    python bench/bench_assembly.py [--presets coarse library] [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np


def _best(f, repeat: int, inner: int = 3) -> float:
    f()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(inner):
            f()
        best = min(best, (time.perf_counter() - t0) / inner)
    return best


def measure(preset: str, thickness_mm: float, repeat: int) -> dict:
    from actuator_fe.assembly import MixedProblem
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.meshing import actuator_mesh

    from actuator_fe.solver import InflationSettings

    tagged = actuator_mesh(thickness_mm, preset=preset, half=True)
    order = InflationSettings().quadrature_order  # the solver's default, as in a library build
    pb = MixedProblem(tagged, {"ecoflex": ecoflex(), "elite": elite_double()}, intorder=order)
    rng = np.random.default_rng(0)
    z = pb.zero_state()
    z[:pb.n_u] = 2e-6 * rng.standard_normal(pb.n_u)
    z[pb.n_u:pb.pc_index] = 1e3 * rng.standard_normal(pb.n_p)
    z[pb.pc_index] = 1e3
    v = pb.cavity_volume(z)
    out = dict(preset=preset, dofs=pb.n_free, nnz=pb.pattern.nnz, order=order)
    out["residual_s"] = _best(lambda: pb.evaluate(z, v, tangent=False), repeat)
    out["tangent_s"] = _best(lambda: pb.evaluate(z, v, tangent=True), repeat)
    pb.fused_kernels = False
    out["residual_numpy_s"] = _best(lambda: pb.evaluate(z, v, tangent=False), repeat)
    pb.fused_kernels = True
    pattern = pb.pattern
    chunked = pattern._bounds
    pattern._bounds = [np.array([0, k.size], dtype=np.int64) for k in pattern._keep]
    out["tangent_one_chunk_s"] = _best(lambda: pb.evaluate(z, v, tangent=True), repeat)
    pattern._bounds = chunked
    return out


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
          f"{'K[s]':>7} {'K_1chunk[s]':>11} {'ratio':>6}")
    for preset in args.presets:
        r = measure(preset, args.thickness, args.repeat)
        print(f"{preset:>8} {r['dofs']:>7d} {r['nnz']:>8d} {r['residual_s']:>7.4f} {r['residual_numpy_s']:>10.4f} "
              f"{r['residual_s'] / r['residual_numpy_s']:>6.2f} {r['tangent_s']:>7.4f} "
              f"{r['tangent_one_chunk_s']:>11.4f} {r['tangent_s'] / r['tangent_one_chunk_s']:>6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
