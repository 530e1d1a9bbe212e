"""Sensitivity of a found design to its input pulse (the paper's Fig. S17a).

Z of the design's target is mapped over a grid of input pressure and duration, with the
design's tubes and thicknesses fixed; all grid points are simulated through the batched
path, in chunks. Points whose simulation leaves the library's range are NaN. Pure: the
design comes in as a `Problem` plus `Candidates` (see `design_from_record`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from actuator_fe.constants import G_PA
from design import lengths as _lengths
from design.evaluate import Candidates, Problem, build_problem, output_times, simulate
from design.objective import TAU_WEIGHT, objective
from design.targets import ResponseTarget, Target, actuator_names
from network.fluid import T_MAX_S
from network.tube_laws import reynolds_number

#: The paper's ranges (Fig. S17a).
PRESSURE_RANGE_KPA = (0.0, 320.0)
DURATION_RANGE_S = (0.0, 12.5)


@dataclass(frozen=True, kw_only=True)
class SensitivityMap:
    """Z over (p_input, t_input).

    Attributes
    ----------
    p_kPa : ndarray, shape (n_p,)
    t_s : ndarray, shape (n_t,)
    Z : ndarray, shape (n_p, n_t)
        Objective; NaN where the simulation failed.
    ok : ndarray of bool, shape (n_p, n_t)
    d_max : ndarray, shape (n_p, n_t)
        Largest d_i at each point.
    peak_reynolds : ndarray, shape (n_p, n_t)
        Largest peak Reynolds number over the tubes at each point (NaN where the
        simulation failed).
    """

    p_kPa: np.ndarray
    t_s: np.ndarray
    Z: np.ndarray
    ok: np.ndarray
    d_max: np.ndarray
    peak_reynolds: np.ndarray


def design_from_record(rec: dict, interpolator, *, response: int = 0) -> tuple[Problem, Candidates]:
    """Rebuild a single-response problem and the design's candidate from design.json.

    Parameters
    ----------
    rec : dict
        A design.json record.
    response : int
        For a two-target design, which target (0 or 1) to score.
    """
    if "responses" in rec:
        acts = rec["responses"][response]["actuators"]
    else:
        acts = rec["actuators"]
    K = np.array([a["target_K"] for a in acts])
    T = np.array([a["target_T"] for a in acts])
    tubes = rec["tubes"]
    radius_mm = np.array([t["radius_mm"] for t in tubes])
    mode = rec.get("mode", "paper")
    feeds = {t["to"]: t["from"] for t in tubes}
    target = Target(name=str(rec["name"]), responses=(ResponseTarget(K_max=K, T_max=T),),
                    thickness_mm=np.array(rec["thickness_mm"], float), mode=mode,
                    topology=tuple(feeds[a] for a in actuator_names(len(acts))),
                    tau_weight=rec.get("tau_weight", TAU_WEIGHT),
                    tube_radius_mm=radius_mm, tube_law=rec.get("physical_check", {}).get("tube_law", "minor-loss")
                    if mode == "paper" else rec.get("tube_law_optimised", "minor-loss"))
    problem = build_problem(target, interpolator)
    n = len(tubes)
    cand = Candidates(
        xi=np.array([[t["xi"] for t in tubes]]) if mode == "paper" else None,
        length_m=None if mode == "paper" else np.array([[t["length_cm"] * 1e-2 for t in tubes]]),
        radius_m=radius_mm.reshape(1, n) * 1e-3,
        thickness_m=np.array([rec["thickness_mm"]], float) * 1e-3,
        P_input=np.zeros((1, 1)), T_input=np.zeros((1, 1)))
    return problem, cand


def sensitivity_map(problem: Problem, cand: Candidates, p_kPa, t_s, *, chunk: int = 400) -> SensitivityMap:
    """Z of the design (n = 1 candidate) over a pressure x duration grid.

    Parameters
    ----------
    p_kPa : ndarray, shape (n_p,)
        Input pressures [kPa].
    t_s : ndarray, shape (n_t,)
        Pulse durations [s].
    chunk : int
        Systems per batched simulation.
    """
    p_kPa, t_s = np.asarray(p_kPa, float), np.asarray(t_s, float)
    PP, TT = np.meshgrid(p_kPa * 1e3 / G_PA, t_s / T_MAX_S, indexing="ij")
    P, T = PP.ravel(), TT.ravel()
    r = problem.target.responses[0]
    T_out = output_times(float(T.max()))
    Z, ok, dmax, re_max = (np.empty(P.size) for _ in range(4))
    ok = ok.astype(bool)
    for s in range(0, P.size, chunk):
        sl = slice(s, min(P.size, s + chunk))
        m = sl.stop - sl.start
        rep = {k: (None if v is None else np.repeat(v, m, axis=0)) for k, v in vars(cand).items()}
        c = Candidates(**{**rep, "P_input": P[sl, None], "T_input": T[sl, None]})
        resp = simulate(problem, c, T_out=T_out)
        terms = objective(resp.T, resp.K, r.K_max, r.T_max, weight=problem.target.tau_weight, kinks=T[sl],
                          kink_mask=problem.fed_by_source)
        ok[sl] = resp.ok
        Z[sl] = np.where(resp.ok, terms.Z, np.nan)
        dmax[sl] = np.where(resp.ok, terms.d.max(axis=1), np.nan)
        re = reynolds_number(_lengths.peak_flow_m3_s(np.asarray(resp.Q)), c.radius_m).max(axis=1)
        re_max[sl] = np.where(resp.ok, re, np.nan)
    shape = PP.shape
    return SensitivityMap(p_kPa=p_kPa, t_s=t_s, Z=Z.reshape(shape), ok=ok.reshape(shape),
                          d_max=dmax.reshape(shape), peak_reynolds=re_max.reshape(shape))
