"""Candidate vectors -> one batched network simulation -> objective Z.

A `Problem` fixes everything but the design vector: the target, the library's curves,
the topology (the target's tree, by default the paper's chain), the design space and
the simulation settings. `evaluate` maps a population of unit-cube points to physical
variables, simulates the whole population (times the number of target responses) in
one call to `network.batch.simulate_batch`, and scores it with `design.objective`.

Infeasible candidates get a finite penalty above every feasible value, so that CMA-ES
can rank them without crashing: ``Z = Z_bound + violation`` where ``Z_bound`` bounds Z
over all feasible responses and ``violation`` grows with how badly the candidate fails
(how early its simulation left the library's range and how strong its pulse was; how far
below zero a recovered tube length is; how far a tube's peak Reynolds number is above the
target's ``reynolds_limit``, where one is given).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from actuator_fe.interpolation import ActuatorInterpolator
from design import lengths as _lengths
from design.objective import objective
from design.scaling import Block, DesignSpace, VariableMap
from design.targets import Target, TargetError
from network.tube_laws import reynolds_number

#: Output grid of the simulations: spacing FINE_STEP on [0, T_input_max + FINE_MARGIN],
#: where the pulse ends and actuators behind fast tubes turn round within ~1/xi, then
#: COARSE_STEP. Measured on the synthetic library (100 candidates near a fig5a optimum,
#: against a 40001-point reference): max K and argmax within 9.8e-4 and 6.1e-4, Z within
#: 7.2e-4; a uniform 1001-point grid gave 4.7e-3 in max K.
FINE_STEP = 5e-4
COARSE_STEP = 1e-3
FINE_MARGIN = 0.1
#: Integrator tolerances of the design loop (rtol, atol); 1e-5 changed Z by < 1e-5
#: against 1e-6 in the same measurement and halves the cost.
RTOL, ATOL = 1e-5, 1e-8
#: Uniform output points of the final, reported simulation.
REPORT_N_OUT = 20001


def output_times(T_input_max: float) -> np.ndarray:
    """The design loop's output grid, shape (n_T,), from 0 to 1 (see FINE_STEP)."""
    split = min(1.0, T_input_max + FINE_MARGIN)
    fine = np.linspace(0.0, split, int(np.ceil(split / FINE_STEP)) + 1)
    coarse = np.linspace(split, 1.0, int(np.ceil((1.0 - split) / COARSE_STEP)) + 1)
    return np.unique(np.concatenate([fine, coarse]))
#: Shortest tube accepted after the minor-loss correction [m].
MIN_TUBE_LENGTH_M = 0.0
#: Scale of the negative-length violation [m].
_LENGTH_SCALE_M = 0.01


class InfeasibleTargetError(TargetError):
    """The target asks for something the library cannot provide."""


@dataclass(frozen=True, kw_only=True)
class Problem:
    """A design problem ready for evaluation.

    Attributes
    ----------
    target : Target
    interpolator : ActuatorInterpolator
        The library's P(dV; t), K(dV; t).
    space : DesignSpace
        The design vector's blocks: ``xi`` (paper mode) or ``length_cm`` (physical mode),
        ``thickness_mm`` when free, then ``P_input``, ``T_input`` (single response) or
        ``P_input_1``, ``T_input_1``, ``P_input_2``, ``T_input_2``.
    T_out : ndarray, shape (n_T,)
        Output times of the design loop's simulations (`output_times`).
    Z_bound : float
        Upper bound of Z over feasible responses; penalties start here.
    """

    target: Target
    interpolator: ActuatorInterpolator
    space: DesignSpace
    T_out: np.ndarray
    Z_bound: float = field(default=0.0)

    @property
    def topology(self):
        return self.target.network_topology()

    @property
    def fed_by_source(self) -> np.ndarray:
        """Actuators with a tube from the source, shape (n_act,) bool."""
        top = self.topology
        mask = np.zeros(top.n_act, bool)
        mask[top.tube_to[top.tube_from < 0]] = True
        mask[top.tube_from[(top.tube_to < 0) & (top.tube_from >= 0)]] = True
        return mask

    @property
    def n_resp(self) -> int:
        return len(self.target.responses)

    @property
    def mode(self) -> str:
        return self.target.mode

    def pulse_names(self) -> list[tuple[str, str]]:
        if self.n_resp == 1:
            return [("P_input", "T_input")]
        return [(f"P_input_{k + 1}", f"T_input_{k + 1}") for k in range(self.n_resp)]


class UnreachableTargetWarning(UserWarning):
    """A target curvature lies above what the library's actuator can reach."""


def build_problem(target: Target, interpolator: ActuatorInterpolator) -> Problem:
    """Check a target against the library and lay out its design space.

    Raises
    ------
    InfeasibleTargetError
        If a fixed thickness or the free-thickness bounds lie outside the library's
        thickness range.

    Warns
    -----
    UnreachableTargetWarning
        If a target curvature exceeds the largest curvature the library holds for that
        actuator.
    """
    lo_m, hi_m = interpolator.thickness_range_m
    t_lo, t_hi = target.bounds["thickness_mm"]
    where = f"{target.source}: " if target.source else ""
    if target.free_thickness:
        if t_lo < lo_m * 1e3 - 1e-9 or t_hi > hi_m * 1e3 + 1e-9:
            raise InfeasibleTargetError(
                f"{where}bounds.thickness_mm [{t_lo:g}, {t_hi:g}] exceed the library's range "
                f"[{lo_m * 1e3:.4g}, {hi_m * 1e3:.4g}] mm")
    else:
        t = target.thickness_mm
        bad = (t < lo_m * 1e3 - 1e-9) | (t > hi_m * 1e3 + 1e-9)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise InfeasibleTargetError(
                f"{where}thickness_mm of actuator a{k + 1} = {t[k]:g} mm is outside the library's range "
                f"[{lo_m * 1e3:.4g}, {hi_m * 1e3:.4g}] mm")
    K_lib = np.nanmax(interpolator.K, axis=1)                    # per library row
    if target.free_thickness:
        K_avail = np.full(target.n_act, float(np.max(K_lib)))
    else:
        K_avail = np.interp(target.thickness_mm * 1e-3, interpolator.thickness_m, K_lib)
    for r in target.responses:
        # An unreachable curvature is still a well-posed request: the designer gets as
        # close as the library allows, and d_i cannot fall below the shortfall.
        for k in np.nonzero(r.K_max > K_avail * (1 + 1e-9))[0]:
            warnings.warn(
                f"K_max of actuator a{k + 1} = {r.K_max[k]:g} exceeds the largest curvature in the library "
                f"for that actuator ({K_avail[k]:.4g}); d_{k + 1} >= {r.K_max[k] - K_avail[k]:.4g}",
                UnreachableTargetWarning, stacklevel=2)
    b = target.bounds
    blocks = []
    if target.mode == "paper":
        blocks.append(Block(name="xi", size=target.n_tube,
                            map=VariableMap(lower=b["xi"][0], upper=b["xi"][1], kind=target.xi_map)))
    else:
        blocks.append(Block(name="length_cm", size=target.n_tube,
                            map=VariableMap(lower=b["length_cm"][0], upper=b["length_cm"][1],
                                            kind=target.xi_map)))
    if target.free_thickness:
        blocks.append(Block(name="thickness_mm", size=target.n_act,
                            map=VariableMap(lower=t_lo, upper=t_hi)))
    T_out = output_times(b["T_input"][1])
    problem = Problem(target=target, interpolator=interpolator, space=DesignSpace(blocks=()),
                      T_out=T_out)
    for p_name, t_name in problem.pulse_names():
        blocks.append(Block(name=p_name, size=1, map=VariableMap(lower=b["P_input"][0], upper=b["P_input"][1])))
        blocks.append(Block(name=t_name, size=1, map=VariableMap(lower=b["T_input"][0], upper=b["T_input"][1])))
    K_top = float(np.max(K_lib))
    Z_bound = max(float(np.sum(np.hypot(r.K_max + K_top, 1.0) + target.tau_weight)) for r in target.responses)
    return Problem(target=target, interpolator=interpolator, space=DesignSpace(blocks=tuple(blocks)),
                   T_out=T_out, Z_bound=Z_bound)


@dataclass(frozen=True, kw_only=True)
class Candidates:
    """A population in physical variables.

    Attributes
    ----------
    xi : ndarray, shape (n, n_tube) or None
        Tube resistances (paper mode) [1].
    length_m : ndarray, shape (n, n_tube) or None
        Tube lengths (physical mode) [m].
    radius_m : ndarray, shape (n, n_tube)
        Tube radii [m].
    thickness_m : ndarray, shape (n, n_act)
        Top-layer thicknesses [m].
    P_input, T_input : ndarray, shape (n, n_resp)
        Pulse height (normalised by G) and duration (normalised by t_max) per response.
    """

    xi: np.ndarray | None
    length_m: np.ndarray | None
    radius_m: np.ndarray
    thickness_m: np.ndarray
    P_input: np.ndarray
    T_input: np.ndarray

    @property
    def n(self) -> int:
        return self.thickness_m.shape[0]


def decode(problem: Problem, U) -> Candidates:
    """Unit-cube points, shape (n, n_var) -> `Candidates`."""
    v = problem.space.from_unit(U)
    tgt = problem.target
    n = next(iter(v.values())).shape[0]
    if tgt.free_thickness:
        thickness = v["thickness_mm"] * 1e-3
    else:
        thickness = np.broadcast_to(tgt.thickness_mm * 1e-3, (n, tgt.n_act)).copy()
    P = np.concatenate([v[p] for p, _ in problem.pulse_names()], axis=1)
    T = np.concatenate([v[t] for _, t in problem.pulse_names()], axis=1)
    radius = np.broadcast_to(tgt.tube_radius_mm * 1e-3, (n, tgt.n_tube)).copy()
    return Candidates(xi=v.get("xi"), length_m=None if "length_cm" not in v else v["length_cm"] * 1e-2,
                      radius_m=radius, thickness_m=thickness, P_input=P, T_input=T)


def simulate(problem: Problem, cand: Candidates, *, tube_law: str | None = None,
             length_m=None, P_input=None, T_input=None, n_out: int | None = None,
             T_out=None):
    """Simulate every candidate under each of its pulses, in one batch.

    Parameters
    ----------
    tube_law : {'xi', 'minor-loss', 'minor-loss-printed', 'poiseuille'}, optional
        Default: 'xi' in paper mode, the target's physical law in physical mode.
    length_m : ndarray, shape (n, n_tube), optional
        Tube lengths to use with a physical law instead of ``cand.length_m`` (the
        paper-mode designs re-simulated physically).
    P_input, T_input : ndarray, shape (n, n_resp), optional
        Pulses overriding the candidates' own (the sensitivity map).
    n_out, T_out : optional
        A uniform grid of n_out points, or explicit times; default ``problem.T_out``.

    Returns
    -------
    network.batch.BatchResponse
        Systems ordered response-major: system ``k * n + j`` is candidate j under
        pulse k. Shape ``(n_resp * n, ...)``.
    """
    from network.batch import simulate_batch
    from network.schedule import PulseSchedule

    tgt = problem.target
    P = cand.P_input if P_input is None else np.asarray(P_input, float)
    T = cand.T_input if T_input is None else np.asarray(T_input, float)
    n, m = P.shape
    law = tube_law or ("xi" if problem.mode == "paper" else tgt.tube_law)

    def rep(a):
        return np.tile(a, (m, 1))

    thickness = rep(cand.thickness_m)
    if np.all(thickness == thickness[:1]):  # fixed thicknesses: blend the curves once
        thickness = thickness[0]
    curves = problem.interpolator.curves(thickness)
    schedule = PulseSchedule.rectangular(P.T.reshape(-1), T.T.reshape(-1))
    kw = {}
    if law == "xi":
        kw["conductance"] = rep(cand.xi)
    else:
        L = cand.length_m if length_m is None else np.asarray(length_m, float)
        kw["tube_length_m"] = rep(L)
        kw["tube_radius_m"] = rep(cand.radius_m)
    if n_out is not None:
        kw["n_out"] = n_out
    else:
        kw["T_out"] = problem.T_out if T_out is None else T_out
    return simulate_batch(curves, problem.topology, tube_law=law, schedule=schedule,
                          t_end=1.0, rtol=RTOL, atol=ATOL, **kw)


@dataclass(frozen=True, kw_only=True)
class Evaluation:
    """Scores of a population.

    Attributes
    ----------
    Z : ndarray, shape (n,)
        Scalarised objective (``weights``-weighted over responses), penalties included.
    Z_resp : ndarray, shape (n, n_resp)
        Objective per response (penalised where infeasible).
    feasible : ndarray, shape (n,) bool
    terms : list of ObjectiveTerms, one per response, each over n systems
    simulation_ok : ndarray, shape (n,) bool
        False where a simulation left the library's range or failed.
    length_m : ndarray, shape (n, n_tube)
        Paper mode: lengths recovered from xi at each tube's peak flow; physical mode:
        the variables.
    peak_flow_m3_s : ndarray, shape (n, n_tube)
        Largest |q| of each tube over all responses [m^3/s].
    peak_reynolds : ndarray, shape (n, n_tube)
        The Reynolds number at that flow [-].
    messages : list of str
        The failure message of each infeasible candidate ('' when feasible).
    """

    Z: np.ndarray
    Z_resp: np.ndarray
    feasible: np.ndarray
    terms: list
    simulation_ok: np.ndarray
    length_m: np.ndarray
    peak_flow_m3_s: np.ndarray
    peak_reynolds: np.ndarray
    messages: list


def score(problem: Problem, cand: Candidates, response, *, weights=None,
          check_lengths: bool | None = None) -> Evaluation:
    """Objective and feasibility of simulated candidates (see `simulate` for the layout).

    Parameters
    ----------
    weights : sequence of float, shape (n_resp,), optional
        Scalarisation of the responses; default equal weights summing to one (or 1 for a
        single response).
    check_lengths : bool, optional
        Penalise tube lengths below `MIN_TUBE_LENGTH_M` after the minor-loss correction.
        Default: True in paper mode.
    """
    tgt = problem.target
    n, m = cand.n, problem.n_resp
    w = np.full(m, 1.0 / m) if weights is None else np.asarray(weights, float)
    T = np.asarray(response.T, float)
    K = np.asarray(response.K, float)
    Q = np.asarray(response.Q, float)
    ok = np.asarray(response.ok, bool).reshape(m, n)
    messages = np.asarray(response.message, dtype=object).reshape(m, n)
    T_in = cand.T_input.T.reshape(-1)
    terms, Z_resp = [], np.empty((n, m))
    for k, r in enumerate(tgt.responses):
        sl = slice(k * n, (k + 1) * n)
        Kk = np.where(np.isfinite(K[sl]), K[sl], np.nan)
        tk = objective(T, Kk, r.K_max, r.T_max, weight=tgt.tau_weight, kinks=T_in[sl],
                       kink_mask=problem.fed_by_source)
        terms.append(tk)
        Z_resp[:, k] = tk.Z
    sim_ok = np.all(ok, axis=0)
    # Peak flow of each tube over all responses, for the length recovery.
    peak_flow = _lengths.peak_flow_m3_s(Q).reshape(m, n, -1).max(axis=0)
    if problem.mode == "paper":
        L = _lengths.length_from_xi(cand.xi, cand.radius_m, peak_flow, law=tgt.tube_law)
    else:
        L = cand.length_m
    check = (problem.mode == "paper") if check_lengths is None else check_lengths
    # Violations, each >= 0, scaled to order infeasible candidates.
    finite_frac = np.isfinite(K).all(axis=2).mean(axis=1).reshape(m, n).min(axis=0)
    pulse = (cand.P_input / max(tgt.bounds["P_input"][1], 1e-12)
             * cand.T_input / max(tgt.bounds["T_input"][1], 1e-12)).max(axis=1)
    # Leaving the library's range: the earlier, and the stronger the pulse, the worse
    # (in [1, 3)). A negative length: the more negative the worse (in [1, 2)). Both sit
    # above Z_bound + 1, so every infeasible candidate ranks below every feasible one.
    v_lib = np.where(sim_ok, 0.0, 1.0 + (1.0 - finite_frac) + np.clip(pulse, 0.0, 0.999))
    short = np.maximum(MIN_TUBE_LENGTH_M - L, 0.0) if check else np.zeros_like(L)
    excess = np.where(np.isfinite(short), short, 1e9).sum(axis=1) / _LENGTH_SCALE_M
    v_len = np.where(sim_ok & (excess > 0), 1.0 + excess / (1.0 + excess), 0.0)
    # A peak Reynolds number above the target's reynolds_limit: the further the worse, in
    # [1, 2). (peak_flow is finite: non-finite flows, of stopped systems, count as 0.)
    re_peak = reynolds_number(peak_flow, cand.radius_m)
    if tgt.reynolds_limit is None:
        v_re = np.zeros(n)
    else:
        over = np.maximum(re_peak / tgt.reynolds_limit - 1.0, 0.0).sum(axis=1)
        v_re = np.where(sim_ok & (v_len == 0) & (over > 0), 1.0 + over / (1.0 + over), 0.0)
    Z_finite = np.all(np.isfinite(Z_resp), axis=1)
    feasible = (v_lib == 0) & (v_len == 0) & (v_re == 0) & Z_finite
    penalty = problem.Z_bound + 1.0 + v_lib + v_len + v_re + np.where(Z_finite, 0.0, 3.0)
    Z_resp_pen = np.where(feasible[:, None], Z_resp, penalty[:, None])
    Z = np.where(feasible, Z_resp @ w if m > 1 else Z_resp[:, 0], penalty)
    msgs = []
    for j in range(n):
        if feasible[j]:
            msgs.append("")
        elif not sim_ok[j]:
            msgs.append("; ".join(str(messages[k, j]) for k in range(m) if not ok[k, j]) or "simulation failed")
        elif v_len[j] > 0:
            i = int(np.argmin(L[j]))
            msgs.append(f"tube {i + 1} length {L[j, i] * 100:.3g} cm < 0 after the minor-loss correction")
        elif v_re[j] > 0:
            i = int(np.argmax(re_peak[j]))
            msgs.append(f"tube {i + 1} peak Re = {re_peak[j, i]:.4g} > reynolds_limit = {tgt.reynolds_limit:g}")
        else:
            msgs.append("objective not finite")
    return Evaluation(Z=Z, Z_resp=Z_resp_pen, feasible=feasible, terms=terms, simulation_ok=sim_ok,
                      length_m=L, peak_flow_m3_s=peak_flow, peak_reynolds=re_peak, messages=msgs)


def evaluate(problem: Problem, U, *, weights=None) -> Evaluation:
    """Score a population of unit-cube points (one batched simulation).

    Parameters
    ----------
    U : ndarray, shape (n, n_var)
        Points in [0, 1]^n_var.
    weights : sequence of float, shape (n_resp,), optional
        See `score`.
    """
    cand = decode(problem, U)
    response = simulate(problem, cand)
    return score(problem, cand, response, weights=weights)
