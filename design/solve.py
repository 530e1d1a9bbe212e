"""One design run: CMA-ES on a `Problem`, then the found design analysed at full resolution.

`solve` runs the optimiser (`design.optimiser`) on the batch objective of
`design.evaluate`; `analyse` re-simulates the best point on a fine uniform grid, recovers
the tube lengths (`design.lengths`) and, for a paper-mode design, re-simulates those
lengths with the physical (minor-loss) tube law. No file I/O here (see
`design.results_io`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from design import lengths as _lengths
from design.evaluate import REPORT_N_OUT, Candidates, Evaluation, Problem, decode, evaluate, score, simulate
from design.optimiser import OptimisationResult, OptimiserSettings, minimise


@dataclass(frozen=True, kw_only=True)
class PhysicalCheck:
    """A paper-mode design re-simulated with real tube lengths and the physical law.

    Attributes
    ----------
    tube_law : str
    possible : bool
        False when a recovered length is not positive (nothing to simulate).
    message : str
    evaluation : Evaluation or None
    response : BatchResponse or None
    flow_rule : str
        The flow at which the lengths were recovered: 'peak' (SPEC.md) or 'mean'
        (`design.lengths.mean_flow_m3_s`).
    length_m : ndarray, shape (n_tube,) or None
        The lengths simulated [m].
    """

    tube_law: str
    possible: bool
    message: str
    evaluation: Evaluation | None = None
    response: object = None
    flow_rule: str = "peak"
    length_m: np.ndarray | None = None


@dataclass(frozen=True, kw_only=True)
class Design:
    """A found design, analysed.

    Attributes
    ----------
    problem : Problem
    x : ndarray, shape (n_var,)
        Unit-cube point.
    candidate : Candidates
        Its physical variables (n = 1).
    weights : ndarray, shape (n_resp,)
        Scalarisation used for Z.
    evaluation : Evaluation
        Scores on the fine report grid (n = 1).
    response : BatchResponse
        The fine-grid simulation, one system per response.
    optimisation : OptimisationResult or None
    physical : PhysicalCheck or None
        Paper mode only: lengths recovered at each tube's peak flow (SPEC.md).
    physical_mean_flow : PhysicalCheck or None
        Paper mode only: the same with lengths recovered at the mean flow, for comparison.
    """

    problem: Problem
    x: np.ndarray
    candidate: Candidates
    weights: np.ndarray
    evaluation: Evaluation
    response: object
    optimisation: OptimisationResult | None
    physical: PhysicalCheck | None
    physical_mean_flow: PhysicalCheck | None = None


def settings_for(problem: Problem, *, log_dir=None) -> OptimiserSettings:
    """The target's optimiser settings."""
    t = problem.target
    return OptimiserSettings(seed=t.seed, population=t.population, sigma0=t.sigma0,
                             max_generations=t.generation_budget, restarts=t.restarts,
                             diagonal_generations=t.diagonal_phase, log_dir=log_dir)


def solve(problem: Problem, settings: OptimiserSettings, *, weights=None, progress=None,
          objective_wrapper=None) -> Design:
    """Minimise Z for the problem and analyse the best point.

    Parameters
    ----------
    weights : sequence of float, shape (n_resp,), optional
        Scalarisation over responses (multi-objective: (alpha, 1 - alpha)).
    progress : callable, optional
        ``progress(generation, best_Z, sigma, max_std)`` after each generation (max_std: the
        largest standard deviation of the search distribution in the unit cube).
    objective_wrapper : callable, optional
        ``objective_wrapper(fun) -> fun`` around the batch objective (candidates -> Z):
        `design.checkpoint.EvaluationLog.wrap` replays an interrupted run's values.
    """
    def fun(U):
        return evaluate(problem, U, weights=weights).Z

    if objective_wrapper is not None:
        fun = objective_wrapper(fun)

    result = minimise(fun, problem.space.n_var, settings, progress=progress)
    return analyse(problem, result.x, weights=weights, optimisation=result)


def analyse(problem: Problem, x, *, weights=None, optimisation=None) -> Design:
    """Fine-grid scores, tube lengths and the physical check of one unit-cube point."""
    x = np.asarray(x, float).reshape(1, -1)
    cand = decode(problem, x)
    response = simulate(problem, cand, n_out=REPORT_N_OUT)
    ev = score(problem, cand, response, weights=weights)
    w = np.full(problem.n_resp, 1.0 / problem.n_resp) if weights is None else np.asarray(weights, float)
    physical = physical_mean = None
    if problem.mode == "paper":
        law = problem.target.tube_law
        physical = _physical_check(problem, cand, ev.length_m, law, "peak", weights)
        n = problem.n_resp
        q_mean = _lengths.mean_flow_m3_s(np.asarray(response.Q)).reshape(n, 1, -1).max(axis=0)
        L_mean = _lengths.length_from_xi(cand.xi, cand.radius_m, q_mean, law=law)
        physical_mean = _physical_check(problem, cand, L_mean, law, "mean", weights)
    return Design(problem=problem, x=x[0], candidate=cand, weights=w, evaluation=ev,
                  response=response, optimisation=optimisation, physical=physical,
                  physical_mean_flow=physical_mean)


def _physical_check(problem, cand, L, law, rule, weights) -> PhysicalCheck:
    """Simulate recovered lengths L, shape (1, n_tube), with the physical law."""
    if not np.all(L > 0):
        i = int(np.argmin(L[0]))
        return PhysicalCheck(tube_law=law, possible=False, flow_rule=rule, length_m=L[0],
                             message=f"tube {i + 1}: recovered length {L[0, i] * 100:.3g} cm <= 0; "
                                     "the minor losses alone exceed its resistance")
    r_phys = simulate(problem, cand, tube_law=law, length_m=L, n_out=REPORT_N_OUT)
    ev_phys = score(problem, cand, r_phys, weights=weights, check_lengths=False)
    return PhysicalCheck(tube_law=law, possible=True, flow_rule=rule, length_m=L[0],
                         message="ok" if ev_phys.feasible[0] else ev_phys.messages[0],
                         evaluation=ev_phys, response=r_phys)
