"""Do rounded ceiling edges make the actuator's mesh converge faster? (not a test: it measures)

The pressure error of the `library` mesh sits at the chambers' ceiling edges, sharp
re-entrant edges of the solid where the top layer hinges on the walls, and the largest
(I1bar - 3)/Jm there grows as the elements shrink (docs/fe-convergence.md, eleventh and
nineteenth sessions). This script rounds those edges (`ActuatorGeometry.ceiling_fillet_m`)
and inflates one thickness on several mesh presets to ``--max-dv``, as the mesh-convergence
test does (increments up to 0.5), then prints, against the last preset given, the change
in pressure and curvature at fixed volumes, the largest (I1bar - 3)/Jm, and how much more
of the cavity the mesh's flat facets take than the fillets (1: the arcs resolved).

    python bench/fillet_study.py [--thickness 1.5] [--fillet-mm 0.5] [--presets library fine finer]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

POINTS = (1.0, 2.0, 4.0, 6.0, 8.0, 10.0)


def run(t_mm: float, r_mm: float, preset: str, max_dv: float) -> dict:
    """Mesh and inflate one actuator; its curves, costs and fillet resolution."""
    from actuator_fe.constants import V0_M3
    from actuator_fe.geometry import ActuatorGeometry
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.meshing import build_actuator_mesh
    from actuator_fe.solver import InflationSettings, inflate

    geo = ActuatorGeometry(thickness_m=t_mm * 1e-3, ceiling_fillet_m=r_mm * 1e-3)
    t0 = time.perf_counter()
    tagged = build_actuator_mesh(geo.thickness_m, preset, geometry=geo)
    mesh_s = time.perf_counter() - t0
    settings = InflationSettings(max_volume_change=max_dv, max_increment=0.5, volume_scale_m3=V0_M3)
    r = inflate(tagged, {"ecoflex": ecoflex(), "elite": elite_double()}, settings)
    meta = tagged.meta
    resolved = (meta["fillet_volume_mesh_m3"] / meta["fillet_volume_exact_m3"]
                if meta.get("fillet_volume_exact_m3") else float("nan"))
    return dict(preset=preset, dofs=int(r.n_dofs), its=int(np.sum(r.newton_iterations)), mesh_s=mesh_s,
                solve_s=float(r.wall_time_s), stop=r.stop_reason, facets_over_fillets=resolved,
                dV=np.asarray(r.volume_change_m3) / V0_M3, p=np.asarray(r.pressure_Pa),
                kappa=np.asarray(r.curvature_per_m), gent=np.asarray(r.gent_fraction))


def table(runs: list[dict], points) -> list[str]:
    """One line per run: its change against the last run at ``points`` [%]."""
    from actuator_fe.interpolation import curve_at

    def at(row, key):
        return curve_at(row["dV"], row[key], points)

    ref = runs[-1]
    pts = " ".join(f"{x:g}" for x in points)
    lines = [f"{'preset':>14} {'dofs':>7} {'its':>4} {'curve[s]':>8} {'facets':>6}  p [%] at dV = {pts}"
             f"  |  kappa [%]  |  max (I1bar-3)/Jm  |  p [kPa], kappa [1/m] at {points[-1]:g}"]
    for row in runs:
        dp = 100 * (at(row, "p") / at(ref, "p") - 1)
        dk = 100 * (at(row, "kappa") / at(ref, "kappa") - 1)
        g = at(row, "gent")
        lines.append(f"{row['preset']:>14} {row['dofs']:7d} {row['its']:4d} {row['solve_s']:8.1f} "
                     f"{row['facets_over_fillets']:6.2f}  " + " ".join(f"{x:+5.2f}" for x in dp) + "  |  "
                     + " ".join(f"{x:+5.2f}" for x in dk) + "  |  " + " ".join(f"{x:.3f}" for x in g)
                     + f"  |  {at(row, 'p')[-1] / 1e3:.3f}, {at(row, 'kappa')[-1]:.2f}")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thickness", type=float, default=1.5, help="top-layer thickness t [mm]")
    ap.add_argument("--fillet-mm", type=float, default=0.5, help="radius of the ceiling fillets [mm] (0: sharp)")
    ap.add_argument("--presets", nargs="+", default=["library", "library-edges", "fine", "finer"],
                    help="mesh presets, coarse to fine; the last is the reference")
    ap.add_argument("--max-dv", type=float, default=10.0)
    ap.add_argument("--threads", type=int, default=0, help="threads (0: all cores)")
    args = ap.parse_args(argv)
    from actuator_fe import build

    build.limit_threads(args.threads)
    runs = []
    for preset in args.presets:
        runs.append(run(args.thickness, args.fillet_mm, preset, args.max_dv))
        print(f"{preset}: {runs[-1]['solve_s']:.1f} s, stop {runs[-1]['stop']}", file=sys.stderr, flush=True)
    points = [x for x in POINTS if x <= args.max_dv]
    print(f"t = {args.thickness:g} mm, ceiling fillets r = {args.fillet_mm:g} mm; change against "
          f"{args.presets[-1]}; 'facets': cavity volume the facets take at the fillets over the fillets' own")
    print("\n".join(table(runs, points)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
