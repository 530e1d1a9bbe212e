"""Mesh convergence of the actuator: pressure and curvature at fixed volume changes.

The actuator at t = 1.5 and 4.0 mm is inflated on the meshes of the presets in
`CONVERGENCE_PRESETS` (coarsest first) up to ``DV_MAX``; the pressure and the curvature
are interpolated (monotone cubic, between converged points no more than
``MAX_INCREMENT`` apart) at the volume changes ``DV_POINTS`` and compared with the
finest mesh. The ``library`` preset (the shipped library's: 0.75 mm ceiling edges, meshed
at t = 2.75 mm) must be within 2 % of the finest in both, and is; so is ``library-edges``
(0.5 mm edges, meshed at 1.5 mm); ``library-plain`` (no edge refinement, the shipped
library's preset until the twenty-fifth session) is not (a strict expected failure).

Slow (`finer` has 185 698 and 228 906 unknowns at t = 1.5 and 4 mm):
``make test-slow``. Run as a script to print the
table of docs/fe-convergence.md::

    python tests/test_actuator_convergence.py [--out results.json]
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import pytest

THICKNESSES_MM = (1.5, 4.0)
CONVERGENCE_PRESETS = ("coarse", "library-plain", "library-edges", "library", "fine", "finer")
#: Normalised volume changes dV = dv / v0 (v0 = 4078.125 mm^3) where curves are compared.
DV_POINTS = (1.0, 2.0, 4.0, 6.0, 8.0, 10.0)
DV_MAX = 10.0
MAX_INCREMENT = 0.5
LIBRARY_TOLERANCE = 0.02
V0_M3 = 4078.125e-9


def inflate_preset(t_mm: float, preset: str) -> dict:
    """Mesh and inflate one actuator up to ``DV_MAX``; curves and costs as a dict."""
    from actuator_fe.materials import ecoflex, elite_double
    from actuator_fe.meshing import build_actuator_mesh
    from actuator_fe.solver import InflationSettings, inflate

    t0 = time.perf_counter()
    tagged = build_actuator_mesh(t_mm * 1e-3, preset)
    mesh_s = time.perf_counter() - t0
    settings = InflationSettings(max_volume_change=DV_MAX, max_increment=MAX_INCREMENT,
                                 volume_scale_m3=V0_M3)
    r = inflate(tagged, {"ecoflex": ecoflex(), "elite": elite_double()}, settings)
    return {"t_mm": t_mm, "preset": preset, "n_nodes": int(tagged.mesh.p.shape[1]),
            "n_elements": int(tagged.mesh.t.shape[1]), "n_dofs": int(r.n_dofs),
            "mesh_s": mesh_s, "solve_s": float(r.wall_time_s), "stop_reason": r.stop_reason,
            "newton_iterations": int(np.sum(r.newton_iterations)),
            "dV": (np.asarray(r.volume_change_m3) / V0_M3).tolist(),
            "pressure_Pa": np.asarray(r.pressure_Pa).tolist(),
            "curvature_per_m": np.asarray(r.curvature_per_m).tolist()}


def at_points(run: dict, key: str, points=None) -> np.ndarray:
    """A curve interpolated at the volume changes ``points`` (default ``DV_POINTS``;
    NaN beyond the curve's end)."""
    from actuator_fe.interpolation import curve_at

    return curve_at(run["dV"], run[key], DV_POINTS if points is None else points)


def relative_changes(runs: list[dict]) -> dict[str, dict[str, np.ndarray]]:
    """Per preset: (value - finest) / finest at ``DV_POINTS`` for pressure and curvature
    (NaN where a curve does not reach the point)."""
    finest = runs[-1]
    out = {}
    for run in runs:
        out[run["preset"]] = {key: at_points(run, key) / at_points(finest, key) - 1.0
                              for key in ("pressure_Pa", "curvature_per_m")}
    return out


def markdown_table(runs_by_t: dict[float, list[dict]]) -> str:
    """The convergence table: dofs, time, and relative change vs the finest mesh."""
    lines = ["| t [mm] | preset | nodes | tets | dofs | solve [s] | Newton its | quantity | "
             + " | ".join(f"dV = {p:g}" for p in DV_POINTS) + " |",
             "|---|---|---|---|---|---|---|---|" + "---|" * len(DV_POINTS)]
    for t_mm, runs in runs_by_t.items():
        rel = relative_changes(runs)
        for run in runs:
            for key, label in (("pressure_Pa", "p [kPa]"), ("curvature_per_m", "kappa [1/m]")):
                vals = at_points(run, key)
                scale = 1e-3 if key == "pressure_Pa" else 1.0
                cells = []
                for v, d in zip(vals, rel[run["preset"]][key]):
                    if np.isnan(v):
                        cells.append("-")
                    elif run is runs[-1] or np.isnan(d):
                        cells.append(f"{v * scale:.4g}")
                    else:
                        cells.append(f"{v * scale:.4g} ({100 * d:+.2f} %)")
                lines.append(f"| {t_mm:g} | {run['preset']} | {run['n_nodes']} | {run['n_elements']} | "
                             f"{run['n_dofs']} | {run['solve_s']:.0f} | {run['newton_iterations']} | {label} | "
                             + " | ".join(cells) + " |")
    return "\n".join(lines)


_PLAIN_MISSES = pytest.mark.xfail(strict=True, reason=(
    "measured in the eleventh session against `finer` with its ceiling edges refined: "
    "`library-plain` (the shipped library's preset until the twenty-fifth session) is "
    "+3.65 % (t = 1.5 mm) and +3.59 % (4 mm) above it in pressure at dV = 10 (+3.08 % and "
    "+2.10 % against the unrefined `finer`): its edge elements, meshed at 1.5 mm, are "
    "stretched 2.67x at 4 mm (docs/fe-convergence.md)"))


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["library", pytest.param("library-plain", marks=_PLAIN_MISSES),
                                    "library-edges"])
@pytest.mark.parametrize("t_mm", THICKNESSES_MM)
def test_library_preset_within_2_percent_of_the_finest(t_mm, preset, convergence_runs):
    """Measured in the twenty-fifth session: `library` (then named `library-edges-mid`)
    +1.27 % (t = 1.5 mm) and +1.31 % (4 mm) above `finer` in pressure at worst, curvature
    within 0.90 %; in the eleventh, `library-edges` +0.93 % and +1.92 %, curvature within
    0.87 %."""
    runs = convergence_runs(t_mm)
    print("\n" + markdown_table({t_mm: runs}))
    for run in runs:
        assert run["dV"][-1] >= DV_MAX - 1e-9, f"{run['preset']}: stopped early ({run['stop_reason']})"
    rel = relative_changes(runs)[preset]
    for key in ("pressure_Pa", "curvature_per_m"):
        worst = np.nanmax(np.abs(rel[key]))
        assert worst <= LIBRARY_TOLERANCE, f"{key}: {preset} differs from the finest by {100 * worst:.2f} %"


@pytest.fixture(scope="module")
def convergence_runs():
    """The runs of `CONVERGENCE_PRESETS` at one thickness, computed once per module."""
    pytest.importorskip("gmsh")
    cache = {}

    def runs(t_mm):
        if t_mm not in cache:
            cache[t_mm] = [inflate_preset(t_mm, preset) for preset in CONVERGENCE_PRESETS]
        return cache[t_mm]
    return runs


def main(argv=None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description="actuator mesh-convergence table (slow)")
    parser.add_argument("--out", help="also write the raw curves to this JSON file")
    parser.add_argument("--load", help="print the table of a JSON file written by --out")
    args = parser.parse_args(argv)
    if args.load:
        with open(args.load) as f:
            runs_by_t = {float(k): v for k, v in json.load(f).items()}
    else:
        runs_by_t = {t: [inflate_preset(t, p) for p in CONVERGENCE_PRESETS] for t in THICKNESSES_MM}
        if args.out:
            with open(args.out, "w") as f:
                json.dump({str(k): v for k, v in runs_by_t.items()}, f)
    print(markdown_table(runs_by_t))
    return 0


if __name__ == "__main__":
    sys.exit(main())
