"""How much do SPEC.md's geometry decisions matter for bending? (not a test: it measures)

The FE actuator bends about half as much per volume as the paper's (README, "known
gaps"). SPEC.md section 2 had to choose where Table S1 is inconsistent or silent: the
bottom layer t_b = 2t of Elite Double, the walls t_w = 2t, the width w_c + 4t (Table S1's
36-41 mm would be w = 2 w_c + 2t). This script inflates the actuator on one mesh preset
with each decision changed alone and prints pressure and curvature at fixed volumes,
so the note can say which decision could explain the deficit; ``elite_soft`` also
checks how much the stiff layer's modulus matters.

    python bench/geometry_sensitivity.py [--thickness 4.0] [--preset coarse] [--max-dv 6]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def _variant_class(name: str):
    from actuator_fe.geometry import ActuatorGeometry

    if name in ("spec", "elite_soft"):
        return ActuatorGeometry

    class Variant(ActuatorGeometry):
        @property
        def bottom_thickness_m(self):
            return self.thickness_m if name == "bottom_t" else 2.0 * self.thickness_m

        @property
        def wall_thickness_m(self):
            return self.thickness_m if name == "walls_t" else 2.0 * self.thickness_m

        @property
        def width_m(self):
            if name == "width_table_s1":
                return 2.0 * self.chamber_width_m + 2.0 * self.thickness_m
            return self.chamber_width_m + 2.0 * self.wall_thickness_m

    return Variant


VARIANTS = {
    "spec": "SPEC.md: t_b = 2t, t_w = 2t, w = w_c + 4t",
    "bottom_t": "Elite bottom layer t_b = t",
    "walls_t": "side and end walls t_w = t",
    "width_table_s1": "width 2 w_c + 2t (Table S1's 36-41 mm)",
    "elite_soft": "SPEC geometry, Elite shear modulus / 10 (a material check, not a SPEC choice)",
}


def run_variant(name: str, thickness_mm: float, preset: str, max_dv: float) -> dict:
    from actuator_fe.constants import G_PA, KAPPA_REF_PER_M, V0_M3
    from actuator_fe.materials import ELITE_POISSON_RATIO, NeoHookean, ecoflex, elite_double
    from actuator_fe.meshing import build_actuator_mesh
    from actuator_fe.solver import InflationSettings, inflate

    geo = _variant_class(name)(thickness_m=thickness_mm * 1e-3)
    tagged = build_actuator_mesh(geo.thickness_m, preset=preset, half=True, geometry=geo)
    elite = elite_double()
    if name == "elite_soft":
        elite = NeoHookean.from_poisson_ratio(shear_modulus_Pa=elite.shear_modulus_Pa / 10, 
                                                poisson_ratio=ELITE_POISSON_RATIO)
    r = inflate(tagged, {"ecoflex": ecoflex(), "elite": elite},
                InflationSettings(volume_scale_m3=V0_M3, max_volume_change=max_dv))
    dv = r.volume_change_m3 / V0_M3
    return dict(dv=dv, P=r.pressure_Pa / G_PA, K=r.curvature_per_m / KAPPA_REF_PER_M, stop=r.stop_reason,
                wall_s=r.wall_time_s)


def main(argv=None) -> int:
    from scipy.interpolate import PchipInterpolator

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thickness", type=float, default=4.0, help="top-layer thickness t [mm]")
    ap.add_argument("--preset", default="coarse")
    ap.add_argument("--max-dv", type=float, default=6.0)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    args = ap.parse_args(argv)
    at = [v for v in (1.0, 2.0, 4.0, 6.0) if v <= args.max_dv]
    print(f"t = {args.thickness} mm, preset {args.preset}; P = p/G and K = kappa/kappa_ref at dV = dv/v0")
    head = " ".join(f"P@{v:g}  " for v in at) + " " + " ".join(f"K@{v:g}  " for v in at)
    print(f"{'variant':<16} {head} stop")
    base = None
    for name in args.variants:
        res = run_variant(name, args.thickness, args.preset, args.max_dv)
        ok = [v for v in at if v <= res["dv"][-1]]
        P = PchipInterpolator(res["dv"], res["P"])(ok)
        K = PchipInterpolator(res["dv"], res["K"])(ok)
        pad = [float("nan")] * (len(at) - len(ok))
        P, K = np.r_[P, pad], np.r_[K, pad]
        if name == "spec":
            base = K
        ratio = "" if base is None or name == "spec" else f"  K / K_spec at dV {at[-1]:g}: {K[-1] / base[-1]:.2f}"
        print(f"{name:<16} " + " ".join(f"{x:6.3f}" for x in P) + "  " + " ".join(f"{x:6.3f}" for x in K)
              + f"  {res['stop']} ({res['wall_s']:.0f} s){ratio}", flush=True)
    for name in args.variants:
        print(f"  {name}: {VARIANTS[name]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
