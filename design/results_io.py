"""Writing (and reading back) the design's files: design.json and system.toml.

The callers write each set of files atomically (`actuator_fe.atomic.atomic_outputs`:
temporary files renamed together), so an interrupted run never leaves a half-written
result; this module gives the files' texts. The record
uses unit-suffixed keys (``length_cm``, ``p_input_kPa``, ``t_input_s``); normalised
quantities (K, T, xi, P, Z) carry no suffix. ``system.toml`` is in the network's system
format (``docs/system-format.md``), so ``python -m network simulate system.toml``
reproduces the design's response.

design.json (schema ``viscous-sequencing-design`` 1.x), top-level keys:

- ``name``, ``target`` (``shipped:<name>`` or a path), ``mode`` ('paper' | 'physical'),
  ``xi_map``, ``tube_law_optimised``, ``reynolds_limit`` (the constraint, or null), ``tau_weight``
  (w in Z = sum(d_i + w tau_i)), ``Z``,
  ``feasible``, ``message``;
- ``thickness_mm`` (n_act), ``p_input_kPa``, ``t_input_s``, ``P_input`` (p/G),
  ``T_input`` (t/t_max) - for two targets these sit in ``responses[k]`` instead;
- ``actuators``: per actuator ``target_K``, ``target_T``, ``K_max``, ``T_at_max``,
  ``kappa_max_per_m``, ``t_at_max_s``, ``d``, ``tau``, ``dK``, ``dT``, ``dV_max_reached``
  (its largest volume) and ``dV_library_range`` (the library's range at its thickness);
- ``tubes``: ``from``, ``to``, ``xi`` (designed; physical mode: at peak flow),
  ``length_cm`` (paper mode: recovered at the peak flow), ``radius_mm``,
  ``peak_flow_mL_s``, ``peak_reynolds``, ``laminar`` (peak Re <= 2300, the range of the
  tube laws' f_D = 64/Re);
- ``physical_check`` (paper mode): the recovered lengths re-simulated with the minor-loss
  law: ``length_cm``, ``Z``, ``actuators``, ``xi_at_peak_flow``, or ``possible = false``
  and why; ``physical_check_mean_flow``: the same with the lengths recovered at each
  tube's mean flow instead of its peak (a comparison, not SPEC.md's rule);
- ``generations``, ``evaluations``, ``seed``, ``wall_time_s`` and ``optimiser`` (stop
  reason, convergence generation, CPU time, resampled/clipped counts, unit-cube optimum,
  ``still_improving``: the budget ran out while the best Z was still falling;
  ``at_bounds``: the variables that ended within 1e-3 of a bound, with their side);
  ``history`` (per generation best/median Z, sigma, mean and std in the unit cube);
- ``library``: ``path`` (absolute) and ``sha256``; ``files``: the other outputs;
- ``warnings``: sentences on tubes beyond the laminar range, actuators filled to 95 % or
  more of the library's range, and variables on a bound;
- two targets: ``multi_objective.alpha_sweep`` (per alpha Z, Z1, Z2, pareto, tubes,
  pulses) and the compromise's ``responses``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from actuator_fe.constants import G_PA, KAPPA_REF_PER_M
from actuator_fe.plain import plain
from design import lengths as _lengths
from network.fluid import T_MAX_S
from network.tube_laws import LAMINAR_REYNOLDS_LIMIT

SCHEMA = "viscous-sequencing-design"
SCHEMA_VERSION = "1.0"


def json_text(record: dict) -> str:
    """The text of a JSON result file (NaN and infinities as null)."""
    return json.dumps(plain(record, nonfinite_to_none=True), indent=2) + "\n"


def read_design(folder) -> dict:
    """design.json of a results folder."""
    from design.targets import TargetError

    path = Path(folder) / "design.json"
    if not path.is_file():
        raise TargetError(f"{path} does not exist (run `make design` first)")
    try:
        rec = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TargetError(f"{path} cannot be read as JSON ({exc})") from None
    if not isinstance(rec, dict):
        raise TargetError(f"{path} is not a design record (a JSON object)")
    return rec


def response_record(design, evaluation, k: int, response) -> dict:
    """Per-actuator record of response k of an evaluated design (n = 1)."""
    tgt = design.problem.target.responses[k]
    terms = evaluation.terms[k]
    dV = np.asarray(response.dV)[k]
    reached = np.where(np.isfinite(dV), dV, -np.inf).max(axis=0)  # the largest volume of each actuator
    dV_range = design.problem.interpolator.dV_max(design.candidate.thickness_m[0])
    acts = []
    for i in range(tgt.n_act):
        acts.append({
            "index": i + 1,
            "thickness_mm": float(design.candidate.thickness_m[0, i] * 1e3),
            "target_K": float(tgt.K_max[i]), "target_T": float(tgt.T_max[i]),
            "K_max": float(terms.K_max[0, i]), "T_at_max": float(terms.T_at_max[0, i]),
            "kappa_max_per_m": float(terms.K_max[0, i] * KAPPA_REF_PER_M),
            "t_at_max_s": float(terms.T_at_max[0, i] * T_MAX_S),
            "d": float(terms.d[0, i]), "tau": float(terms.tau[0, i]),
            "dK": float(terms.dK[0, i]), "dT": float(terms.dT[0, i]),
            "dV_max_reached": float(reached[i]), "dV_library_range": float(dV_range[i]),
        })
    ok = bool(np.asarray(response.ok).reshape(-1)[k])
    return {"label": tgt.label, "Z": float(terms.Z[0]), "simulation_ok": ok,
            "message": str(np.asarray(response.message).reshape(-1)[k]), "actuators": acts}


def design_record(design, *, library_path, library_sha256, target_source="") -> dict:
    """The JSON record of a `design.solve.Design`."""
    p = design.problem
    tgt = p.target
    cand = design.candidate
    ev = design.evaluation
    top = p.topology
    names = ["source", *top.actuators]
    peak = ev.peak_flow_m3_s[0]
    radius = cand.radius_m[0]
    L = ev.length_m[0]
    if p.mode == "paper":
        xi = cand.xi[0]
    else:
        xi = _lengths.xi_at_flow(L, radius, peak, law=tgt.tube_law)
    tubes = []
    for e in range(top.n_tube):
        re = float(ev.peak_reynolds[0, e])
        tubes.append({
            "index": e + 1, "from": names[top.tube_from[e] + 1], "to": names[top.tube_to[e] + 1],
            "xi": float(xi[e]), "length_cm": float(L[e] * 100), "radius_mm": float(radius[e] * 1e3),
            "peak_flow_mL_s": float(peak[e] * 1e6), "peak_reynolds": re,
            "laminar": not re > LAMINAR_REYNOLDS_LIMIT,  # NaN (no radius): laminar, as the network says
        })
    pulses = [{"P_input": float(cand.P_input[0, k]), "T_input": float(cand.T_input[0, k]),
               "p_input_kPa": float(cand.P_input[0, k] * G_PA / 1e3),
               "t_input_s": float(cand.T_input[0, k] * T_MAX_S)} for k in range(p.n_resp)]
    rec = {
        "schema": SCHEMA, "schema_version": SCHEMA_VERSION,
        "name": tgt.name, "target": tgt.source or target_source, "mode": tgt.mode,
        "xi_map": tgt.xi_map, "tube_law_optimised": "xi" if tgt.mode == "paper" else tgt.tube_law,
        "reynolds_limit": tgt.reynolds_limit, "tau_weight": tgt.tau_weight,
        "Z": float(ev.Z[0]), "feasible": bool(ev.feasible[0]), "message": ev.messages[0],
        "thickness_mm": (cand.thickness_m[0] * 1e3).tolist(),
        "tubes": tubes,
    }
    if p.n_resp == 1:
        rec.update(pulses[0])
        r = response_record(design, ev, 0, design.response)
        rec["actuators"] = r["actuators"]
        rec["simulation_ok"] = r["simulation_ok"]
    else:
        rec["weights"] = design.weights.tolist()
        rec["responses"] = []
        for k in range(p.n_resp):
            r = response_record(design, ev, k, design.response)
            r.update(pulses[k])
            rec["responses"].append(r)
    for key, ph in (("physical_check", design.physical),
                    ("physical_check_mean_flow", design.physical_mean_flow)):
        if ph is None:
            continue
        entry = {"tube_law": ph.tube_law, "flow_rule": ph.flow_rule, "possible": ph.possible,
                 "message": ph.message, "length_cm": (np.asarray(ph.length_m) * 100).tolist()}
        if ph.possible:
            entry["Z"] = float(ph.evaluation.Z[0])
            entry["xi_at_peak_flow"] = _lengths.xi_at_flow(
                ph.length_m, radius, ph.evaluation.peak_flow_m3_s[0], law=ph.tube_law).tolist()
            rs = [response_record(design, ph.evaluation, k, ph.response) for k in range(p.n_resp)]
            if p.n_resp == 1:
                entry.update({"actuators": rs[0]["actuators"], "simulation_ok": rs[0]["simulation_ok"]})
            else:
                entry["responses"] = rs
        rec[key] = entry
    o = design.optimisation
    if o is not None:
        h = o.history
        rec["optimiser"] = {
            "method": "CMA-ES (pycma ask/tell)", "seed": o.seed, "generations": o.generations,
            "evaluations": o.evaluations, "wall_time_s": o.wall_s, "cpu_time_s": o.cpu_s,
            "converged_generation": o.converged_generation, "converged_wall_time_s": o.converged_wall_s,
            "converged_cpu_time_s": o.converged_cpu_s,
            "max_generations": tgt.generation_budget, "diagonal_generations": tgt.diagonal_phase,
            "stop_reason": o.stop_reason, "still_improving": o.still_improving,
            "recent_gain": o.recent_gain, "population": tgt.population, "sigma0": tgt.sigma0,
            "restarts": tgt.restarts, "runs": int(h.run.max()) + 1,
            "resampled": int(h.resampled.sum()), "clipped": int(h.clipped.sum()),
            "x_unit": design.x.tolist(), "labels": p.space.labels,
            "at_bounds": at_bounds(design.x, p.space.labels),
        }
        rec.update({"generations": o.generations, "evaluations": o.evaluations, "seed": o.seed,
                    "wall_time_s": o.wall_s})
        rec["history"] = {"best_Z": h.best_Z, "median_Z": h.median_Z, "best_so_far": h.best_so_far,
                          "sigma": h.sigma, "mean": h.mean, "std": h.std, "run": h.run}
    rec["library"] = {"path": str(Path(library_path).resolve()), "sha256": library_sha256}
    rec["warnings"] = design_warnings(rec)
    return rec


#: An actuator filled to this fraction of the library's range at its thickness is flagged.
RANGE_EDGE = 0.95
#: How close to 0 or 1 (in the unit cube) a variable counts as sitting on its bound.
BOUND_TOL = 1e-3


def at_bounds(x_unit, labels) -> list[dict]:
    """The variables of a unit-cube point within `BOUND_TOL` of a bound: label and side."""
    x = np.asarray(x_unit, float)
    return [{"label": str(lab), "side": "lower" if v < 0.5 else "upper", "x_unit": float(v)}
            for lab, v in zip(labels, x) if min(v, 1.0 - v) < BOUND_TOL]


def design_warnings(rec) -> list[str]:
    """What a user should know before trusting a design record, one sentence each: tubes
    whose peak flow is beyond the laminar range the tube laws assume (f_D = 64/Re),
    actuators filled to `RANGE_EDGE` of the library's range at their thickness, and
    variables that ended on a bound."""
    out = []
    for t in rec["tubes"]:
        if not t["laminar"]:
            out.append(f"tube {t['index']}: peak Re = {t['peak_reynolds']:.4g} > {LAMINAR_REYNOLDS_LIMIT:g}; "
                       "the tube law assumes laminar flow (f_D = 64/Re), so the modelled flow there is likely too high")
    for r in [rec] if "actuators" in rec else rec.get("responses", []):
        for a in r.get("actuators", []):
            used = a.get("dV_max_reached", 0.0) / a.get("dV_library_range", np.inf)
            if used >= RANGE_EDGE:
                where = f" ({r['label']})" if "label" in r else ""
                out.append(f"actuator {a['index']}{where} fills to dV = {a['dV_max_reached']:.4g}, {used:.0%} of "
                           f"the library's range at t = {a['thickness_mm']:.3g} mm: the design rests on the "
                           "last points of the FE curves there (`make library-report` gives why each ended)")
    bounds = rec.get("optimiser", {}).get("at_bounds", [])
    if bounds:
        out.append("on a bound: " + ", ".join(f"{b['label']} ({b['side']})" for b in bounds)
                   + "; the optimum may lie beyond it: widen the target's [bounds] where the physics "
                   "allows (not P_input or T_input below 0, nor thicknesses beyond the library's)")
    return out


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return json.dumps(str(v))


def system_toml(design, *, library_path=None, physical: bool = False, k: int = 0,
                n_out: int = 20001) -> str:
    """The design as a network system file (its response k, i.e. its k-th pulse).

    Parameters
    ----------
    library_path : path-like, optional
        Written as ``library`` (absolute) unless None (then the network's default).
    physical : bool
        Paper mode: write the recovered lengths with the physical tube law instead of
        the designed xi (the physical check's system).
    n_out : int
        Output times of the network's simulation.
    """
    p = design.problem
    tgt = p.target
    cand = design.candidate
    top = p.topology
    L = design.evaluation.length_m[0]
    law = "xi" if (p.mode == "paper" and not physical) else tgt.tube_law
    lines = [f"# Designed by `python -m design run` for target {tgt.name!r}"
             + (f" (response {k + 1})" if p.n_resp > 1 else "") + ".",
             f"name = {_toml_value((tgt.name if p.n_resp == 1 else f'{tgt.name}-{k + 1}') + ('-physical' if physical else ''))}"]
    if library_path is not None:
        lines.append(f"library = {_toml_value(str(Path(library_path).resolve()))}")
    lines += ["", "[input]",
              f"pressure_kPa = {_toml_value(cand.P_input[0, k] * G_PA / 1e3)}",
              f"duration_s = {_toml_value(cand.T_input[0, k] * T_MAX_S)}",
              "", "[model]", f"tube_law = {_toml_value(law)}", f"t_max_s = {_toml_value(T_MAX_S)}",
              f"n_out = {int(n_out)}"]
    for i, name in enumerate(top.actuators):
        lines += ["", "[[actuator]]", f"name = {_toml_value(name)}",
                  f"thickness_mm = {_toml_value(cand.thickness_m[0, i] * 1e3)}"]
    names = ["source", *top.actuators]
    for e in range(top.n_tube):
        lines += ["", "[[tube]]", f"from = {_toml_value(names[top.tube_from[e] + 1])}",
                  f"to = {_toml_value(names[top.tube_to[e] + 1])}"]
        if law == "xi":
            lines.append(f"xi = {_toml_value(cand.xi[0, e])}")
            if L[e] > 0:
                lines.append(f"length_cm = {_toml_value(L[e] * 100)}")
        else:
            lines.append(f"length_cm = {_toml_value(L[e] * 100)}")
        lines.append(f"radius_mm = {_toml_value(cand.radius_m[0, e] * 1e3)}")
    return "\n".join(lines) + "\n"
