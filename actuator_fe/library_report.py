"""The tables of a library's report (valid ranges, stop reasons, plateau pressures,
holdout errors, the paper's Fig. 3 cases), as markdown.

    python -m actuator_fe.library_report library/actuators.h5 [--fig3] > report.md

``--fig3`` runs ``python -m network simulate`` (as a subprocess: the FE stage does not
import the network) on the three validation systems of Fig. 3 with this library.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

from .constants import G_PA, V0_M3
from .features import curve_plateau
from .library import ActuatorLibrary, LibraryFormatError, describe_stop, read_library
from .loo import format_table, leave_one_out, subset_study

#: The validation systems of Fig. 3 (SPEC.md section 7) shipped with the network.
FIG3_SYSTEMS = ("fig3c", "fig3d", "fig3e")
#: The paper's statements about them.
FIG3_PAPER = {"fig3c": "both bend together, to about 40 1/m",
              "fig3d": "actuator 2 bends later and less, actuator 1 more",
              "fig3e": "both reach about 45 1/m, at different times"}


def stop_text(curve) -> str:
    """A raw curve's stop reason in the report's words (`describe_stop`)."""
    return describe_stop(curve.stop_reason, str(curve.meta.get("solver_message", "")))


def validity_table(lib: ActuatorLibrary) -> str:
    """Per thickness: points, valid range, why it ends, plateau pressure, cost."""
    rows = ["| t [mm] | FE points | valid dV range (dv / v0) | dv max [mm^3] | K at end | stop reason "
            "| plateau p [kPa] (P = p/G) | dofs | wall [s] |",
            "|---|---|---|---|---|---|---|---|---|"]
    for i, c in enumerate(lib.raw):
        dv, p, k = c.valid_points()
        pl = curve_plateau(c)
        plat = pl.pressure_Pa
        m = c.meta
        rows.append(f"| {c.thickness_m * 1e3:.3f} | {dv.size} | 0 .. {lib.dV_max[i]:.3f} | {dv[-1] * 1e9:.0f} "
                    f"| {k[-1] / lib.kappa_ref_per_m:.3f} | {stop_text(c)} | {plat / 1e3:.2f} ({plat / G_PA:.3f}; {pl.kind}, dV {pl.volume_change_m3 / V0_M3:.2f}) "
                    f"| {m.get('n_dofs', '-')} | {m.get('wall_time_s', float('nan')):.0f} |")
    return "\n".join(rows)


def fig3_results(library_path, systems_dir=None) -> dict[str, dict]:
    """Simulate the Fig. 3 systems with the network CLI on a library.

    Returns
    -------
    dict
        System name -> ``{"rc", "message", "actuators": [{name, thickness_mm,
        kappa_max_per_m, K_max, t_at_max_s}, ...]}``.
    """
    repo = Path(__file__).resolve().parent.parent
    systems_dir = Path(systems_dir) if systems_dir else repo / "network" / "examples"
    out = {}
    with tempfile.TemporaryDirectory(prefix="fig3-") as tmp:
        for name in FIG3_SYSTEMS:
            folder = Path(tmp) / name
            r = subprocess.run([sys.executable, "-m", "network", "simulate", str(systems_dir / f"{name}.toml"),
                                "--out", str(folder), "--library", str(Path(library_path).resolve())],
                               capture_output=True, text=True, cwd=repo, timeout=600)
            resp = folder / "response.json"
            data = json.loads(resp.read_text()) if resp.is_file() else {}
            out[name] = {"rc": r.returncode, "message": data.get("message", r.stderr.strip()[-300:]),
                         "actuators": [{k: a.get(k) for k in ("name", "thickness_mm", "kappa_max_per_m",
                                                              "K_max", "t_at_max_s")}
                                       for a in data.get("actuators", [])]}
    return out


def _num(value, spec: str) -> str:
    """A number of response.json, or "n/a" where it holds null (a value not computed)."""
    return "n/a" if value is None else format(value, spec)


def fig3_table(results: dict[str, dict]) -> str:
    rows = ["| case | actuator | t [mm] | kappa_max [1/m] (K_max) | at t [s] | paper |", "|---|---|---|---|---|---|"]
    for name, res in results.items():
        for a in res["actuators"]:
            rows.append(f"| {name} | {a['name']} | {_num(a['thickness_mm'], '.2f')} | "
                        f"{_num(a['kappa_max_per_m'], '.1f')} ({_num(a['K_max'], '.3f')}) | "
                        f"{_num(a['t_at_max_s'], '.2f')} | {FIG3_PAPER[name]} |")
        if res["rc"] != 0:
            rows.append(f"| {name} | (exit {res['rc']}) | | {res['message']} | | |")
    return "\n".join(rows)


def report(lib: ActuatorLibrary, *, fig3: bool = False) -> str:
    """The markdown tables of a library."""
    parts = [f"Library `{lib.path}`: {lib.thickness_m.size} thickness{'es' if lib.thickness_m.size != 1 else ''}, mesh preset "
             f"`{(lib.attrs.get('mesh') or {}).get('preset')}`, git `{lib.attrs.get('git_commit')}`, "
             f"created {lib.attrs.get('created')}.", "", "### Valid ranges, stop reasons, plateau pressures", "",
             validity_table(lib), ""]
    n = lib.thickness_m.size
    if n >= 3:
        parts += ["### Leave-one-out in thickness (each interior thickness from its two neighbours)", "",
                  format_table(leave_one_out(lib.thickness_m, lib.dV, lib.P, lib.K)), ""]
    for step in (2, 3):
        if n >= 2 * step + 1:
            parts += [f"### Every {step}{'nd' if step == 2 else 'rd'} thickness kept, the others predicted", "",
                      format_table(subset_study(lib.thickness_m, lib.dV, lib.P, lib.K, step)), ""]
    if fig3 and lib.path is not None:
        parts += ["### Fig. 3 validation cases (network on this library)", "",
                  fig3_table(fig3_results(lib.path)), ""]
    return "\n".join(parts)


def main(argv=None) -> int:
    from .cli_base import OneLineParser

    prog = "python -m actuator_fe.library_report"
    ap = OneLineParser(prog=prog, description="Print a library's tables (valid ranges, stop reasons, plateau "
                                        "pressures, holdout errors, the paper's Fig. 3 cases) as markdown.")
    ap.add_argument("library", help="the library .h5 file (e.g. library/actuators.h5)")
    ap.add_argument("--fig3", action="store_true", help="also simulate the Fig. 3 cases with the network")
    args = ap.parse_args(argv)
    path = Path(args.library)
    try:
        lib = read_library(path)
    except (LibraryFormatError, OSError) as exc:  # a bad file is one line, not a traceback
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    print(report(lib, fig3=args.fig3))
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["validity_table", "fig3_results", "fig3_table", "report"]
