"""Two library files of the same thicknesses compared curve by curve (not a test: it measures).

For each thickness: where each file's curve ends, and over the volumes both cover
(dV from 0.3, past the first steps, to the shorter end) the largest relative change
in pressure and the largest change in K, each curve taken through its raw FE points
(PCHIP, as the tests and docs/fe-convergence.md compare curves).

    python bench/compare_libraries.py library/actuators.h5 library/actuators-edges.h5
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def compare(path_a, path_b, n: int = 400, start_dV: float = 0.3) -> list[dict]:
    """Rows of the comparison, one per thickness (the files must share their thicknesses)."""
    from scipy.interpolate import PchipInterpolator

    from actuator_fe.library import read_library

    a, b = read_library(path_a), read_library(path_b)
    if a.thickness_m.shape != b.thickness_m.shape or not np.allclose(a.thickness_m, b.thickness_m):
        raise ValueError("the two libraries have different thicknesses")
    rows = []
    for ca, cb in zip(a.raw, b.raw):
        curves = []
        for lib, c in ((a, ca), (b, cb)):
            dv, p, k = c.valid_points()
            dV = dv / lib.v0_m3
            curves.append((dV, PchipInterpolator(dV, p / lib.G_Pa), PchipInterpolator(dV, k / lib.kappa_ref_per_m)))
        top = min(curves[0][0][-1], curves[1][0][-1])
        if top <= start_dV:
            raise ValueError(f"t = {ca.thickness_m * 1e3:.3f} mm: the curves share no volumes beyond dV = {start_dV}")
        x = np.linspace(start_dV, top, n)
        Pa, Pb = curves[0][1](x), curves[1][1](x)
        dK = np.abs(curves[1][2](x) - curves[0][2](x))
        rel = np.abs(Pb - Pa) / np.abs(Pa)
        rows.append(dict(t_mm=ca.thickness_m * 1e3, end_a=curves[0][0][-1], end_b=curves[1][0][-1], common=top,
                         dP_rel=float(rel.max()), dP_at=float(x[np.argmax(rel)]), dK=float(dK.max()),
                         dK_at=float(x[np.argmax(dK)])))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", help="first library .h5")
    ap.add_argument("b", help="second library .h5")
    args = ap.parse_args(argv)
    try:
        rows = compare(args.a, args.b)
    except (OSError, ValueError) as exc:
        print(f"compare_libraries: {exc}", file=sys.stderr)
        return 2
    print(f"A = {args.a}\nB = {args.b}")
    print("| t [mm] | end dV A | end dV B | max abs(P_B - P_A) / P_A | at dV | max abs(K_B - K_A) | at dV |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['t_mm']:.3f} | {r['end_a']:.2f} | {r['end_b']:.2f} | {100 * r['dP_rel']:.3f} % | "
              f"{r['dP_at']:.2f} | {r['dK']:.4f} | {r['dK_at']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
