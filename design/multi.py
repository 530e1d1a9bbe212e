"""Multi-objective design: one system, two target responses (Eq. 11, S62-S66).

The tubes (and thicknesses) are shared; each response has its own input pulse
(P1, T1), (P2, T2). For every alpha of the sweep, CMA-ES minimises
Z = alpha Z1 + (1 - alpha) Z2 with both pulses simulated in the same batch. The sweep's
optima give the Pareto front; the compromise is the alpha whose optimum has the smallest
Z1 + Z2 (the paper's Fig. S18c criterion).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from design.evaluate import Problem
from design.optimiser import OptimiserSettings
from design.solve import analyse, solve


@dataclass(frozen=True, kw_only=True)
class Sweep:
    """Result of an alpha sweep.

    Attributes
    ----------
    alpha : ndarray, shape (n_alpha,)
    designs : list of Design, one per alpha
    Z1, Z2 : ndarray, shape (n_alpha,)
        Per-response objectives of each alpha's optimum (fine grid).
    pareto : ndarray of bool, shape (n_alpha,)
        Non-dominated points among the sweep's optima.
    compromise : int
        Index of the smallest Z1 + Z2 among the feasible optima.
    """

    alpha: np.ndarray
    designs: list
    Z1: np.ndarray
    Z2: np.ndarray
    pareto: np.ndarray
    compromise: int


def pareto_mask(Z1, Z2) -> np.ndarray:
    """Non-dominated points of (Z1, Z2), both minimised; shape (n,) bool."""
    Z1, Z2 = np.asarray(Z1, float), np.asarray(Z2, float)
    n = Z1.size
    keep = np.ones(n, bool)
    for i in range(n):
        dominated = (Z1 <= Z1[i]) & (Z2 <= Z2[i]) & ((Z1 < Z1[i]) | (Z2 < Z2[i]))
        keep[i] = not np.any(dominated)
    return keep


def sweep(problem: Problem, settings: OptimiserSettings, alphas, *, progress=None,
          log_dir=None, checkpoints=None, resumed=None) -> Sweep:
    """Solve the weighted problem for each alpha.

    Parameters
    ----------
    alphas : sequence of float in [0, 1]
    progress : callable, optional
        ``progress(k_alpha, alpha, generation, best_Z, sigma, max_std)``.
    log_dir : Path, optional
        pycma's files go to ``log_dir/alpha_<k>``.
    checkpoints : object with ``load(k, alpha)`` and ``save(k, alpha, result)``, optional
        (`design.checkpoint.SweepCheckpoints`): an alpha whose optimisation was saved is
        analysed from its saved result instead of being optimised again; each new one is
        saved as it ends, and the generations of an unfinished one are replayed from its
        `evaluation_log`.
    resumed : callable, optional
        ``resumed(k_alpha, alpha)`` for each alpha taken from a checkpoint.
    """
    if problem.n_resp != 2:
        raise ValueError("a sweep needs a target with two responses")
    designs = []
    alphas = np.asarray(alphas, float)
    for k, a in enumerate(alphas):
        weights = (a, 1.0 - a)
        saved = None if checkpoints is None else checkpoints.load(k, a)
        if saved is not None:
            designs.append(analyse(problem, saved.x, weights=weights, optimisation=saved))
            if resumed is not None:
                resumed(k, a)
            continue
        s = replace(settings, seed=settings.seed + k,
                    log_dir=None if log_dir is None else log_dir / f"alpha_{k:02d}")
        cb = None if progress is None else (lambda g, z, sg, sd, k=k, a=a: progress(k, a, g, z, sg, sd))
        log = None if checkpoints is None else checkpoints.evaluation_log(k, a)
        try:
            designs.append(solve(problem, s, weights=weights, progress=cb,
                                 objective_wrapper=None if log is None else log.wrap))
        except BaseException:  # interrupted: keep this alpha's generations for the next run
            if log is not None:
                log.flush()
            raise
        if checkpoints is not None:
            checkpoints.save(k, a, designs[-1].optimisation)
            log.clear()
    Z1 = np.array([d.evaluation.Z_resp[0, 0] for d in designs])
    Z2 = np.array([d.evaluation.Z_resp[0, 1] for d in designs])
    feasible = np.array([bool(d.evaluation.feasible[0]) for d in designs])
    total = np.where(feasible, Z1 + Z2, np.inf)
    return Sweep(alpha=alphas, designs=designs, Z1=Z1, Z2=Z2,
                 pareto=pareto_mask(np.where(feasible, Z1, np.inf), np.where(feasible, Z2, np.inf)) & feasible,
                 compromise=int(np.argmin(total)))
