"""The solver's 14-point tetrahedral rule against a positive 8-point degree-3 rule (not a test).

The 8-point rule has two orbits of four points, (a, a, a, 1 - 3a) in barycentric
coordinates and their permutations, with positive weights. Its parameters solve the
moment conditions of degrees 0, 2 and 3 (degree 1 holds by symmetry) and of the degree-4
moment of sum(lambda_i^4); no rule of such orbits integrates every degree-4 polynomial
exactly. The script prints its largest monomial errors, then, in the same process, per
mesh preset at t = 2.9 mm and a small random state, the best of ``--repeat`` timings of
the parts of a Newton iteration's assembly with each rule (the candidates interleaved):
the element tangent kernels, the cavity terms, the scatter into the matrix and one
residual. With ``--curve`` it also runs one whole curve with each rule, one after the
other, and prints its work, its end and P, K and the Gent fraction at the same volumes.
The rule is swapped into scikit-fem for the measurement only: the solver is not changed.

    python bench/quadrature_rule.py [--presets coarse library] [--repeat 7] [--curve coarse]
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import math
import os
import sys
import time

import numpy as np


def _orbit_rule(u1: float, u2: float, w1: float):
    """Barycentric points (8, 4) and weights (8,) summing to 1 of two orbits at centroid
    offsets u (a = 1/4 + u) with orbit weights w1 and 1 - w1."""
    lam, w = [], []
    for u, wk in ((u1, w1), (u2, 1.0 - w1)):
        for k in range(4):
            point = np.full(4, 0.25 + u)
            point[k] = 0.25 - 3.0 * u
            lam.append(point)
            w.append(wk / 4.0)
    return np.array(lam), np.array(w)


def _moment(e) -> float:
    """Mean of prod(lambda_i^e_i) over a tetrahedron."""
    return 6.0 * math.prod(math.factorial(k) for k in e) / math.factorial(sum(e) + 3)


def monomial_errors(lam, w, degree: int) -> np.ndarray:
    return np.array([np.sum(w * np.prod(lam ** np.array(e), axis=1)) - _moment(e)
                     for e in itertools.product(range(degree + 1), repeat=4) if sum(e) <= degree])


def degree3_rule():
    """The 8-point rule on scikit-fem's reference tetrahedron: points (3, 8), weights (8,)."""
    from scipy.optimize import fsolve

    # the orbit sums of u^2, u^3, u^4 that degrees 2 and 3 and the mean of sum(lambda^4) need
    m4 = (_moment((4, 0, 0, 0)) * 4 - 1 / 64 - 4.5 / 80 - 24 / 960) / 84

    def equations(x):
        u1, u2, w1 = x
        return [w1 * u1 ** k + (1 - w1) * u2 ** k - m for k, m in ((2, 1 / 80), (3, -1 / 960), (4, m4))]

    u1, u2, w1 = fsolve(equations, [-0.14, 0.08, 0.45], xtol=1e-13)
    lam, w = _orbit_rule(u1, u2, w1)
    if not (0 < w1 < 1 and np.all(lam >= 0) and np.max(np.abs(monomial_errors(lam, w, 3))) < 1e-12):
        raise RuntimeError("degree3_rule: the moment equations gave no positive interior rule")
    return np.ascontiguousarray(lam[:, 1:].T), w / 6.0


@contextlib.contextmanager
def tet_rule(order: int, rule):
    """scikit-fem's tetrahedral rule of ``order`` replaced by ``rule`` (points, weights)."""
    import skfem.quadrature as quadrature

    plain = quadrature.get_quadrature_tet
    quadrature.get_quadrature_tet = lambda n: rule if n == order else plain(n)
    try:
        yield
    finally:
        quadrature.get_quadrature_tet = plain


def _problems(preset: str, thickness_mm: float, order: int, rule):
    from actuator_fe.assembly import MixedProblem
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.meshing import actuator_mesh

    tagged = actuator_mesh(thickness_mm, preset=preset, half=True)
    mats = {"ecoflex": ecoflex(), "elite": elite_double()}
    problems = {"14": MixedProblem(tagged, mats, intorder=order)}
    with tet_rule(order, rule):
        problems["8"] = MixedProblem(tagged, mats, intorder=order)
    return problems


def assembly_times(preset: str, thickness_mm: float, order: int, rule, repeat: int) -> dict:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_assembly import _best, small_random_state

    from actuator_fe.kernels import cavity_terms

    problems = _problems(preset, thickness_mm, order, rule)
    z, v = small_random_state(problems["14"])
    fns = {}
    for q, pb in problems.items():
        ev = pb.evaluate(z, v, tangent=False)
        cav = pb._cavity_args(pb.nodal_displacement(z))

        def kernels(pb=pb, ev=ev):
            return [b for part, pts in zip(pb.parts, ev.points) for b in pb._material_blocks(part, *pts)]

        def cavity(pb=pb, cav=cav):
            return cavity_terms(*cav, order=2, pairs=pb.cav_pairs, scale=-z[pb.pc_index])

        _, g, hu = cavity()
        blocks = kernels() + [hu, -g.reshape(pb.cav_udofs.shape)]  # as `MixedProblem.with_tangent` sums them
        fns[f"kernels{q}"] = (lambda: None, kernels)
        fns[f"cavity{q}"] = (lambda: None, cavity)
        fns[f"scatter{q}"] = (lambda: None, lambda pb=pb, blocks=blocks: pb.pattern.assemble(blocks))
        fns[f"residual{q}"] = (lambda: None, lambda pb=pb: pb.evaluate(z, v, tangent=False))
    best = _best(fns, repeat)
    r14, r8 = (problems[q].evaluate(z, v, tangent=False).residual for q in ("14", "8"))
    best["residual_change"] = float(np.linalg.norm(r8 - r14) / np.linalg.norm(r14))
    best["dofs"] = problems["14"].n_free
    return best


def curve(preset: str, thickness_mm: float, rule=None, order: int = 5):
    from actuator_fe import solver as S
    from actuator_fe.constants import V0_M3
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.meshing import actuator_mesh

    tagged = actuator_mesh(thickness_mm, preset=preset, half=True)
    settings = S.InflationSettings(volume_scale_m3=V0_M3)
    with tet_rule(order, rule) if rule is not None else contextlib.nullcontext():
        return S.inflate(tagged, {"ecoflex": ecoflex(), "elite": elite_double()}, settings)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="*", default=["coarse", "library"])
    ap.add_argument("--thickness", type=float, default=2.9, help="top-layer thickness [mm]")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--curve", metavar="PRESET", help="also one whole curve with each rule on PRESET")
    args = ap.parse_args(argv)

    from actuator_fe import build
    build.limit_threads(args.threads)
    from actuator_fe.solver import InflationSettings

    order = InflationSettings().quadrature_order
    pts, w = degree3_rule()
    lam = np.column_stack([1 - pts.sum(axis=0), pts.T])
    print(f"8-point rule: a = {lam[0, 1]:.12f} (weight {6 * w[0]:.12f}), {lam[4, 1]:.12f} "
          f"(weight {6 * w[4]:.12f}); largest monomial error up to degree 3 "
          f"{np.max(np.abs(monomial_errors(lam, 6 * w, 3))):.1e}, degree 4 "
          f"{np.max(np.abs(monomial_errors(lam, 6 * w, 4))):.1e}")
    print(f"the solver's rule: order {order}; t = {args.thickness} mm, {args.threads} threads, "
          f"best of {args.repeat}, interleaved")
    for preset in args.presets:
        r = assembly_times(preset, args.thickness, order, (pts, w), args.repeat)
        print(f"{preset} ({r['dofs']} dofs; residual changed by {r['residual_change']:.1e} relative)")
        parts = ("kernels", "cavity", "scatter", "residual")
        for part in parts:
            print(f"  {part:9s} 14 points {r[part + '14'] * 1e3:8.2f} ms   8 points {r[part + '8'] * 1e3:8.2f} ms"
                  f"   ratio {r[part + '8'] / r[part + '14']:.3f}")
        full14, full8 = (sum(r[part + q] for part in parts) for q in ("14", "8"))
        print(f"  tangent + one residual: {full14 * 1e3:.2f} ms against {full8 * 1e3:.2f} ms, "
              f"saving {(full14 - full8) * 1e3:.2f} ms per Newton iteration")
    if args.curve:
        from actuator_fe.constants import G_PA, KAPPA_REF_PER_M, V0_M3

        runs = {}
        for name, rule in (("14 points", None), ("8 points", (pts, w))):
            t0 = time.perf_counter()
            res = curve(args.curve, args.thickness, rule, order)
            runs[name] = res
            dv = res.volume_change_m3 / V0_M3
            t = res.timings
            print(f"{args.curve} curve, {name}: {time.perf_counter() - t0:.1f} s, {len(dv) - 1} steps, "
                  f"{t['newton_iterations']} Newton iterations, {t['n_factor']} factorisations, "
                  f"{t['n_inertia_corrections']} inertia corrections; {res.stop_reason} at dV {dv[-1]:.3f}")
        common = min(r.volume_change_m3[-1] for r in runs.values()) / V0_M3
        print(f"at the same volumes (linear interpolation; dV up to {common:.2f}):")
        print("   dV | " + " | ".join(f"{n}: P, K, (I1bar-3)/Jm" for n in runs))
        for x in np.linspace(common / 8, common, 8):
            cells = []
            for res in runs.values():
                dv = res.volume_change_m3 / V0_M3
                cells.append(f"{np.interp(x, dv, res.pressure_Pa) / G_PA:.4f}, "
                             f"{np.interp(x, dv, res.curvature_per_m) / KAPPA_REF_PER_M:.4f}, "
                             f"{np.interp(x, dv, res.gent_fraction):.3f}")
            print(f"{x:6.2f} | " + " | ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
