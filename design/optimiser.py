"""CMA-ES in the unit cube through pycma's ask/tell loop (SPEC.md section 6).

The objective is a batch function: it receives the whole population, shape
``(popsize, n_var)``, and returns Z, shape ``(popsize,)``; `design.evaluate` makes that one
network simulation per generation.

Settings follow the paper: population 50, sigma0 = 0.4, bounds [0, 1] by rejection and
resampling. Where the paper is silent or unusable:

- the start x0 is drawn uniformly in [0, 1]^n from the seed (the paper's standard normal
  start lies mostly outside the cube);
- resampling is capped (``max_resamples`` rounds); a point still outside is clipped, so a
  generation always completes;
- all randomness comes from ``numpy.random.default_rng(seed)``: pycma receives its normal
  sampler through the ``randn`` option and ``seed = nan``, so it neither reseeds nor draws
  from NumPy's global generator (also after a diagonal phase, whose end makes pycma build
  a sampler on the global generator; it is handed ours); same seed, same run;
- pycma's data files go to ``log_dir`` (``verb_filenameprefix``), or nowhere; its
  ``cma_signals.in`` lookup in the working directory is switched off.

Stopping: ``max_generations``, or no improvement of the best Z by more than ``tol_Z``
within ``patience`` generations, or every coordinate's standard deviation below ``tol_x``
(pycma's sigma alone can stay large while the covariance collapses), or pycma's own
criteria.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True, kw_only=True)
class OptimiserSettings:
    """CMA-ES settings.

    Attributes
    ----------
    seed : int
        Seed of every random draw of the run.
    population : int
        lambda, candidates per generation.
    sigma0 : float
        Initial step size in the unit cube.
    max_generations : int
    max_resamples : int
        Rounds of resampling for out-of-bounds points before clipping.
    tol_Z : float
        An improvement of the best Z smaller than this does not count [1].
    patience : int
        Stop after this many generations without an improvement of more than ``tol_Z``.
    tol_x : float
        Stop when every coordinate's standard deviation (sigma sqrt(diag C), unit cube)
        is below this: the distribution has collapsed onto a point.
    diagonal_generations : int
        Generations of each run with a diagonal covariance matrix before the full one
        (pycma's ``CMA_diagonal``, which refuses 1); 0: full from the start (the paper's
        CMA-ES).
    restarts : int
        After a run stops before ``max_generations``, start again from a new uniform x0
        (same random stream) this many times, within the same generation budget; the
        best point of all runs is the result. 0 is the paper's single run.
    converged_tol : float
        A run counts as converged at the first generation whose best-so-far Z is within
        ``max(converged_tol, converged_tol * Z_final)`` of the final best.
    log_dir : Path or None
        Folder for pycma's data files (None: no files).
    """

    seed: int = 1
    population: int = 50
    sigma0: float = 0.4
    max_generations: int = 200
    max_resamples: int = 100
    tol_Z: float = 1e-4
    patience: int = 25
    tol_x: float = 1e-3
    restarts: int = 0
    diagonal_generations: int = 0
    converged_tol: float = 1e-2
    log_dir: Path | None = None

    def __post_init__(self):
        for key, lo in (("population", 2), ("max_generations", 1), ("max_resamples", 0), ("patience", 1),
                        ("restarts", 0), ("diagonal_generations", 0)):
            v = getattr(self, key)
            if not isinstance(v, int) or isinstance(v, bool) or v < lo:
                raise ValueError(f"OptimiserSettings `{key}` must be an integer >= {lo}, got {v!r}")
        if self.diagonal_generations == 1:
            raise ValueError("OptimiserSettings `diagonal_generations` must be 0 or >= 2 (pycma refuses 1)")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"OptimiserSettings `seed` must be an integer >= 0, got {self.seed!r}")
        if not (0 < self.sigma0 <= 1):
            raise ValueError(f"OptimiserSettings `sigma0` must lie in (0, 1], got {self.sigma0!r}")
        if not (self.tol_Z >= 0 and self.converged_tol >= 0 and self.tol_x >= 0):
            raise ValueError("OptimiserSettings `tol_Z`, `tol_x` and `converged_tol` must be >= 0")


@dataclass(frozen=True, kw_only=True)
class History:
    """Per-generation record of a run (n_gen generations).

    Attributes
    ----------
    best_Z, median_Z : ndarray, shape (n_gen,)
        Best and median Z of each generation's population.
    best_so_far : ndarray, shape (n_gen,)
    sigma : ndarray, shape (n_gen,)
        Step size after the generation's update.
    mean, std : ndarray, shape (n_gen, n_var)
        Distribution mean and per-coordinate standard deviation (sigma * sqrt(diag C)) in
        the unit cube, after the update.
    best_x : ndarray, shape (n_gen, n_var)
        Best point of each generation.
    resampled, clipped : ndarray, shape (n_gen,) int
        Points redrawn for leaving the cube, and points finally clipped.
    wall_s : ndarray, shape (n_gen,)
        Elapsed wall time at the end of each generation [s].
    run : ndarray, shape (n_gen,) int
        Which run (0 = first, then restarts) each generation belongs to.
    cpu_s : ndarray, shape (n_gen,)
        Elapsed CPU time of this process at the end of each generation [s] (on a shared
        machine the honest measure of the work done).
    """

    best_Z: np.ndarray
    median_Z: np.ndarray
    best_so_far: np.ndarray
    sigma: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    best_x: np.ndarray
    resampled: np.ndarray
    clipped: np.ndarray
    wall_s: np.ndarray
    cpu_s: np.ndarray
    run: np.ndarray


@dataclass(frozen=True, kw_only=True)
class OptimisationResult:
    """Outcome of a run.

    Attributes
    ----------
    x : ndarray, shape (n_var,)
        Best point found, in the unit cube.
    Z : float
        Its objective.
    generations, evaluations : int
    converged_generation : int
        First generation (1-based) within the convergence tolerance of the final Z.
    converged_wall_s, converged_cpu_s : float
        Wall and CPU time at that generation [s].
    stop_reason : str
    wall_s, cpu_s : float
    seed : int
    history : History
    recent_gain : float
        How much the best Z fell over the last ``patience`` generations (all of them if
        fewer) [1].
    still_improving : bool
        The generation budget ran out while the best Z was still falling by more than
        ``tol_Z`` per ``patience`` generations: more generations would likely pay.
    """

    x: np.ndarray
    Z: float
    generations: int
    evaluations: int
    converged_generation: int
    converged_wall_s: float
    converged_cpu_s: float
    stop_reason: str
    wall_s: float
    cpu_s: float
    seed: int
    history: History
    recent_gain: float = 0.0
    still_improving: bool = False


def sample_in_bounds(ask: Callable[[int], np.ndarray], n: int, max_resamples: int):
    """Draw n points inside [0, 1]^d by rejection and resampling, capped, then clipped.

    Parameters
    ----------
    ask : callable
        ``ask(k)`` returns k new samples, shape (k, d).
    n : int
    max_resamples : int
        Rounds of redrawing the out-of-bounds points before clipping them.

    Returns
    -------
    X : ndarray, shape (n, d)
        Every entry within [0, 1].
    resampled, clipped : int
        Points redrawn, and points clipped after the last round.
    """
    X = np.array(ask(n), dtype=float)
    resampled = 0
    for _ in range(max_resamples):
        bad = np.nonzero(np.any((X < 0) | (X > 1), axis=1))[0]
        if bad.size == 0:
            break
        X[bad] = np.array(ask(bad.size), dtype=float)
        resampled += bad.size
    out = np.any((X < 0) | (X > 1), axis=1)
    return np.clip(X, 0.0, 1.0), resampled, int(np.count_nonzero(out))


def minimise(fun: Callable[[np.ndarray], np.ndarray], n_var: int, settings: OptimiserSettings, *,
             progress: Callable[[int, float, float, float], None] | None = None) -> OptimisationResult:
    """Minimise a batch objective over [0, 1]^n_var with CMA-ES.

    Parameters
    ----------
    fun : callable
        ``fun(X)`` with X shape (population, n_var) returns Z, shape (population,),
        finite (penalties, not NaN, for infeasible points).
    n_var : int
    settings : OptimiserSettings
    progress : callable, optional
        Called after each generation with (generation, best Z so far, sigma, max std). The
        largest standard deviation (the largest of pycma's ``stds``, sigma times the square
        root of C's diagonal) is the search's width in the cube; sigma alone can grow by orders of magnitude while C shrinks (an optimum on a
        bound, with rejection sampling).

    Returns
    -------
    OptimisationResult
    """
    import cma

    rng = np.random.default_rng(settings.seed)
    x0 = rng.uniform(0.0, 1.0, size=n_var)

    def randn(*shape):
        return rng.standard_normal(shape)

    opts = {
        "popsize": settings.population,
        "seed": np.nan,                     # never touch NumPy's global generator
        "randn": randn,
        "maxiter": settings.max_generations,
        "verbose": -9,
        "verb_disp": 0,
        "signals_filename": "",
        "tolfun": 0.0,                      # our own tol_Z/patience rule instead
        "tolfunhist": 0.0,
        "tolflatfitness": 10**9,
        "tolx": 1e-9,
    }
    if settings.diagonal_generations:
        opts["CMA_diagonal"] = settings.diagonal_generations
    if settings.log_dir is not None:
        log = Path(settings.log_dir)
        log.mkdir(parents=True, exist_ok=True)
        opts.update({"verb_filenameprefix": str(log) + "/", "verb_log": 1, "verbose": -1})
    else:
        opts.update({"verb_log": 0})
    rec = {k: [] for k in ("best_Z", "median_Z", "best_so_far", "sigma", "mean", "std",
                           "best_x", "resampled", "clipped", "wall_s", "cpu_s", "run")}
    best_x, best_Z = x0.copy(), np.inf
    evaluations, reasons = 0, []
    t0, c0 = time.perf_counter(), time.process_time()
    gen = 0
    for run in range(settings.restarts + 1):
        if run > 0:
            x0 = rng.uniform(0.0, 1.0, size=n_var)  # a fresh start from the same stream
            if settings.log_dir is not None:
                opts["verb_filenameprefix"] = str(Path(settings.log_dir) / f"restart_{run}") + "/"
        state = np.random.get_state()
        es = cma.CMAEvolutionStrategy(x0, settings.sigma0, opts)
        np.random.set_state(state)
        last_improvement_gen, ref_Z, run_best = gen, np.inf, np.inf
        while True:
            gen += 1
            X, n_res, n_clip = sample_in_bounds(lambda k: es.ask(k), settings.population,
                                                settings.max_resamples)
            Z = np.asarray(fun(X), dtype=float)
            if Z.shape != (settings.population,) or not np.all(np.isfinite(Z)):
                raise ValueError("the objective must return finite values, one per candidate")
            evaluations += Z.size
            es.tell(list(X), Z.tolist())
            # pycma makes a new full sampler when a diagonal phase ends, with NumPy's global
            # generator as its normal source: hand it ours again (else runs drift apart)
            if getattr(es.sm, "randn", randn) is not randn:
                es.sm.randn = randn
            if settings.log_dir is not None:
                es.logger.add()  # pycma's data files (outcmaes*.dat) in log_dir
            i = int(np.argmin(Z))
            if Z[i] < best_Z:
                best_Z, best_x = float(Z[i]), X[i].copy()
            run_best = min(run_best, float(Z[i]))
            if run_best < ref_Z - settings.tol_Z:
                ref_Z, last_improvement_gen = run_best, gen
            rec["best_Z"].append(float(Z[i]))
            rec["median_Z"].append(float(np.median(Z)))
            rec["best_so_far"].append(best_Z)
            rec["sigma"].append(float(es.sigma))
            rec["mean"].append(np.array(es.mean, dtype=float))
            rec["std"].append(np.array(es.stds, dtype=float))  # sigma * sqrt(diag C)
            rec["best_x"].append(X[i].copy())
            rec["resampled"].append(n_res)
            rec["clipped"].append(n_clip)
            rec["wall_s"].append(time.perf_counter() - t0)
            rec["cpu_s"].append(time.process_time() - c0)
            rec["run"].append(run)
            if progress is not None:
                progress(gen, best_Z, float(es.sigma), float(np.max(rec["std"][-1])))
            if gen >= settings.max_generations:
                reason = "max_generations"
                break
            if np.all(rec["std"][-1] < settings.tol_x):
                reason = f"all standard deviations < {settings.tol_x:g}"
                break
            if gen - last_improvement_gen >= settings.patience:
                reason = f"no improvement > {settings.tol_Z:g} in {settings.patience} generations"
                break
            stop = es.stop()
            if stop:
                reason = ", ".join(f"{k}={v}" for k, v in stop.items())
                break
        reasons.append(reason)
        if gen >= settings.max_generations:
            break
    stop_reason = "; ".join(f"run {k + 1}: {r}" for k, r in enumerate(reasons)) if len(reasons) > 1 else reasons[0]
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    hist = History(**{k: np.asarray(v) for k, v in rec.items()})
    tol = max(settings.converged_tol, settings.converged_tol * best_Z)
    conv = int(np.argmax(hist.best_so_far <= best_Z + tol))
    window = hist.best_so_far[max(0, gen - 1 - settings.patience):]
    recent_gain = float(window[0] - window[-1]) if np.isfinite(window[0]) else float("inf")
    return OptimisationResult(x=best_x, Z=best_Z, generations=gen, evaluations=evaluations,
                              converged_generation=conv + 1, converged_wall_s=float(hist.wall_s[conv]),
                              converged_cpu_s=float(hist.cpu_s[conv]), stop_reason=stop_reason,
                              wall_s=wall, cpu_s=cpu, seed=settings.seed, history=hist,
                              recent_gain=recent_gain,
                              still_improving=(reasons[-1] == "max_generations"
                                               and recent_gain > settings.tol_Z))
