"""Where the Newton iterations of one inflation curve go (not a test: it measures).

Runs `inflate` on a committed (or freshly meshed) half actuator and logs every Newton
attempt: converged, failed (abandoned or cut back) and rescue attempts, with their
iterations and wall time, then prints the totals and every fourth point of the curve.
Settings of `InflationSettings` are given as ``name=value`` (Python literals).

    python bench/continuation_attempts.py 2.9 coarse [max_volume_change=60.0 ...] [--attempts]
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("thickness", type=float, help="top-layer thickness [mm]")
    ap.add_argument("preset", help="mesh preset (coarse, library, fine)")
    ap.add_argument("settings", nargs="*", help="InflationSettings overrides, name=value")
    ap.add_argument("--threads", type=int, default=int(os.environ.get("NT", "1")))
    ap.add_argument("--attempts", action="store_true", help="print every attempt")
    ap.add_argument("--histories", action="store_true",
                    help="with --attempts: also the scaled residual history of each rescue attempt "
                         "and of each attempt of more than max_newton_iterations iterations")
    args = ap.parse_args(argv)

    from actuator_fe import build
    build.limit_threads(args.threads)
    from actuator_fe import solver as S
    try:
        overrides = S.parse_overrides(args.settings)
    except ValueError as exc:
        ap.error(str(exc))
    from actuator_fe.constants import G_PA, KAPPA_REF_PER_M, V0_M3
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.meshing import actuator_mesh

    tagged = actuator_mesh(args.thickness, preset=args.preset, half=True)

    log = []  # (converged, iterations, target volume [m^3], seconds, message, rescue)
    plain_run = S._Newton.run

    def logged_run(self, z, vt, v0, settings=None):
        t0 = time.perf_counter()
        out = plain_run(self, z, vt, v0, settings)
        log.append((out[0], out[3], vt, time.perf_counter() - t0, out[5], settings is not None, list(out[4])))
        return out

    S._Newton.run = logged_run  # measurement only: the solver is not changed
    r = S.inflate(tagged, {"ecoflex": ecoflex(), "elite": elite_double()},
                  S.InflationSettings(volume_scale_m3=V0_M3, **overrides))
    S._Newton.run = plain_run

    def total(select):
        rows = [e for e in log if select(e)]
        return sum(e[1] for e in rows), sum(e[3] for e in rows), len(rows)

    ok, failed, rescue = (total(lambda e: e[0] and not e[5]), total(lambda e: not e[0] and not e[5]),
                          total(lambda e: e[5]))
    dv = r.volume_change_m3 / V0_M3
    print(f"t = {args.thickness} mm {args.preset} {overrides}: {r.wall_time_s:.1f} s, "
          f"{len(dv) - 1} steps, {r.timings['newton_iterations']} Newton iterations "
          f"(converged attempts {ok[0]} in {ok[1]:.1f} s, failed {failed[0]} in {failed[2]} attempts / "
          f"{failed[1]:.1f} s, rescue {rescue[0]} / {rescue[1]:.1f} s), "
          f"{r.timings['n_rescued_steps']} rescued steps, "
          f"{r.timings['n_inertia_corrections']} inertia corrections, {r.timings['n_factor']} factorisations; "
          f"stop {r.stop_reason} at dV = {dv[-1]:.3f}, "
          f"K = {r.curvature_per_m[-1] / KAPPA_REF_PER_M:.3f}")
    print(r.message)
    for i in list(range(0, len(dv), 4)) + [len(dv) - 1]:
        print(f"  dV {dv[i]:7.3f}  P {r.pressure_Pa[i] / G_PA:6.3f}  "
              f"K {r.curvature_per_m[i] / KAPPA_REF_PER_M:6.3f}  (I1bar-3)/Jm {r.gent_fraction[i]:.3f}")
    if args.attempts:
        v_ref = r.cavity_volume_m3[0]
        for conv, its, vt, sec, msg, resc, hist in log:
            dv_t = (vt * r.volume_factor - v_ref) / V0_M3
            print(f"  {'ok  ' if conv else 'FAIL'} {'rescue' if resc else '      '} dV {dv_t:8.4f} "
                  f"{its:3d} its {sec:5.2f} s {msg}")
            if args.histories and (resc or its > r.settings["max_newton_iterations"]):
                print("      residuals " + " ".join(f"{x:.1e}" for x in hist))
    return 0


if __name__ == "__main__":
    sys.exit(main())
