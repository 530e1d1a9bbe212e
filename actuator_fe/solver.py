"""Volume-controlled inflation: bordered Newton with adaptive volume continuation.

``inflate`` drives the cavity volume of a `TaggedMesh` from its undeformed value up,
step by step. At each step the cavity pressure is the Lagrange multiplier of the volume
constraint and the whole bordered system is solved by Newton's method (factored as a
whole: it stays regular at the pressure plateau, where ``K_uu - p_c H`` is singular).

- Newton: full Newton by default (2-3 iterations per step on the actuator and the
  sphere), whose last iterations, once the residual is small, are chord steps on the
  attempt's latest factors (``chord_below``); modified Newton (factors kept while the
  residual contracts, across steps too) on request.
- Predictor: secant extrapolation of the two last converged states (all unknowns);
  an attempt that wanders off is abandoned early and retried from the last state (one
  that runs out of iterations is cut back instead, ``retry_after_exhausted``).
  Attempts from the last state after the first reuse its evaluation and factors
  (`_Newton.anchor_at`): the tangent does not depend on the target volume.
- Safeguard: backtracking on the step length when a trial state is inadmissible
  (``J <= 0`` at a quadrature point, or a Gent material at its locking limit) or does
  not reduce the scaled residual.
- Step control: the volume increment grows by ``growth`` after an easy step and is
  halved after a failed one; below ``min_increment`` a few persistent attempts with
  larger increments are made (past a crease-like local instability, `_rescue`), and
  if they fail the run stops with a reason.
- Stops: curvature ``K = kappa/kappa_ref`` reaches ``curvature_stop``, the volume
  change reaches ``max_volume_change``, a Gent material nears its limit, ``max_steps``,
  or a failure. Each stop is recorded in `InflationResult.stop_reason`, never raised.

Volume of a symmetric model: each symmetry plane that touches the cavity halves the
modelled cavity, so the reported (full actuator) volume is ``2^k`` times the modelled
one for ``k`` such planes (1 for a half actuator, 3 for a sphere octant), unless
``meta['volume_factor']`` states it. A mesh with ``meta['half'] = True`` whose symmetry
plane does not touch the cavity is rejected as inconsistent.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np
import scipy.sparse as sp

from actuator_fe.assembly import MixedProblem
from actuator_fe.curvature import fit_circle_curvature
from actuator_fe.linsolve import SymmetricSolver

__all__ = ["inflate", "InflationSettings", "InflationResult", "StopReason", "REFERENCE_CURVATURE_PER_M"]

#: First word of the message of an attempt abandoned for stalling (`retry_after_stall`).
_STALLED = "stalled"
#: Message of an attempt that ran out of iterations (`retry_after_exhausted`).
_EXHAUSTED = "no convergence in max_newton_iterations"
_LINE_SEARCHES = ("residual", "projected", "merit")
_MERIT_ABOVE = 1e-4  # the merit search works above this scaled residual, the residual search below

#: kappa_ref = pi / l with l = 75 mm [1/m] (SPEC.md section 4).
REFERENCE_CURVATURE_PER_M = math.pi / 0.075


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a . b without BLAS: OpenBLAS runs a dot product of this length on its own
    threads, which then spin beside numba's in the next evaluation (measured: 10 ms
    residual evaluations took up to 100 ms after one)."""
    return float(np.sum(a * b))


def _reraise_interrupt(exc: Exception) -> None:
    """A Ctrl-C or SIGTERM that a compiled kernel wrapped is not a failed attempt."""
    from .interrupts import interrupted

    if interrupted(exc):
        raise KeyboardInterrupt from exc


class StopReason:
    """Why a continuation stopped (the strings stored in `InflationResult.stop_reason`)."""

    CURVATURE_REACHED = "curvature_reached"
    MAX_VOLUME = "max_volume_reached"
    GENT_LIMIT = "gent_limit"
    MAX_STEPS = "max_steps"
    INCREMENT_TOO_SMALL = "increment_below_minimum"
    SUCCESSFUL = (CURVATURE_REACHED, MAX_VOLUME, GENT_LIMIT)


@dataclass(frozen=True, kw_only=True)
class InflationSettings:
    """Tolerances and continuation controls (echoed in every result for provenance).

    Volumes are normalised by ``volume_scale_m3`` (default: the undeformed cavity volume
    of the full model).

    Parameters
    ----------
    max_volume_change : float
        Largest normalised volume change ``dV``; stops there. The default (60) is a
        guard beyond the physical stops: on the coarse actuators the continuation ended
        (4-point quadrature) at the Gent limit at dV = 25.1 (t = 1.5 mm), 34.4 (2.9 mm)
        and 32.4 (4 mm). The library build uses the same default.
    initial_increment, min_increment, max_increment : float
        Normalised volume increments of the continuation. ``max_increment`` is 0.4 since
        the twenty-sixth session (0.5 before): on the `library` mesh at t = 3.286 mm the
        0.5 steps ended the curve where Newton failed at dV = 21.23 (0.946 of the lock,
        630 s), while 0.4 and 0.25 both passed that spot to the 0.98 Gent check at dV =
        36.34 (449 s) and 36.10 (637 s); at 3.643 and 4 mm 0.4 ends where 0.5 does
        (dV 25.85 and 29.38; docs/fe-convergence.md). Below ``min_increment`` (0.02
        since the seventh session; 0.002 before) the rescue takes over: halving on to
        0.002 cost many 4-iteration failures at crease-like spots, and starting the
        rescue sooner passed spots that had stopped curves (coarse t = 4 mm: Gent stop
        at dV 22.2 against 17.2; 2.9 mm: 33.2 against 29.6) with 11-15 % fewer Newton
        iterations on `library` (t = 2.571, 4 mm: same stops; docs/fe-convergence.md).
    growth : float
        Increment factor after a step that took at most ``easy_iterations``.
    cutback : float
        Increment factor after a failed step.
    easy_iterations : int
        A step is easy (the increment grows) when it took at most this many Newton
        iterations; one that took more than twice as many is hard (the increment
        shrinks by ``cutback``).
    curvature_stop : float
        Stop when ``K = kappa/kappa_ref`` reaches this (ignored without a bottom edge).
    reference_curvature_per_m : float
        kappa_ref [1/m].
    max_steps : int
        Largest number of converged steps.
    residual_tol : float
        Convergence when the scaled residual norm (forces over ``G_min`` times the
        cavity area, pressure equations over the solid volume, volume constraint over
        the cavity volume) falls below this.
    max_newton_iterations : int
        Newton iterations (linear solves) per attempt before the step counts as failed
        (three times as many for modified Newton, whose iterations are cheap).
    divergence_factor, stall_iterations, stall_reduction : float, int, float
        An attempt is abandoned when the scaled residual exceeds ``divergence_factor``
        times its initial value, or is still above it after ``stall_iterations``, or
        (from that iteration on) has not fallen by ``stall_reduction`` over the last
        three iterations (0 disables this test): in its basin Newton gains far more,
        and near a local instability of the mesh (a crease at a chamber corner) it only
        oscillates, so a cut-back is cheaper.
    rescue_increments, rescue_iterations : tuple of float, int
        When the increment falls below ``min_increment``, these increments are tried
        from the last converged state, each with ``rescue_iterations`` Newton
        iterations and no stall test, before the run stops (see `_rescue`); an empty
        tuple disables it. Rescued steps are counted in
        ``InflationResult.timings['n_rescued_steps']``.
    rescue_gent_limit : float or None
        No rescue (neither pass) from a last converged state whose largest
        (I1bar - 3)/Jm is at or above this: the run stops there as a Newton failure near
        the Gent limit. 0.97 (default since the nineteenth session): no rescue from a
        state at 0.973-0.976 of the lock landed in the curves traced attempt by attempt
        (the eighteenth build's t = 2.929 and 3.286 mm and the benchmark's `library`
        curve: 12 increments of up to 30 iterations, 11-21 s each), while the one
        rescue known to carry a curve near the lock started at 0.962 (t = 4 mm,
        sixteenth build; docs/fe-convergence.md, "Nineteenth session"). None: rescue
        wherever Newton fails (the solver before; left out of the key).
    pseudo_transient_increments : tuple of float
        Increments of a second rescue pass, by pseudo-transient continuation (see
        `_Newton.relax`), tried from the last converged state when the Newton rescue
        attempts have failed, each with ``rescue_iterations`` iterations; an empty
        tuple (default) disables it. Counted in
        ``InflationResult.timings['n_pseudo_transient_steps']``.
    pseudo_transient_damping : float
        Initial damping c0 of the pseudo-transient iterations, relative to the
        displacement block's diagonal.
    newton : {'full', 'modified'}
        'full' (default): a fresh tangent and factorisation every iteration.
        'modified': keep the factors (across steps too) while the residual contracts
        by ``refresh_ratio``; it paid on the t = 4 mm actuator (24 s against 41 s to
        dV = 4) but not at t = 1.5 and 2.9 mm, where fresh tangents were needed anyway.
    refresh_ratio : float
        Modified Newton refreshes the tangent after an iteration that reduced the
        scaled residual by less than this factor; so does full Newton after a chord step.
    chord_below : float or None
        Full Newton: an iteration that starts below this scaled residual solves with the
        attempt's latest factors (a chord step: no tangent, no factorisation), and keeps
        doing so while each chord step contracts the residual by ``refresh_ratio``; a
        chord step that does not decrease it is redone with a fresh tangent. Near the
        solution Newton converges quadratically with a large constant (scaled residual
        1.3e-4 -> 8.7e-7 -> 2.5e-11) and a chord step contracts by about 0.06, so two
        chord steps replace the last fresh one. None: a fresh tangent every iteration.
        Chord iterations are counted in ``InflationResult.timings['n_chord_iterations']``.
    max_backtracks : int
        Step-length halvings per Newton iteration.
    residual_growth : float
        A Newton step with fresh factors is accepted when the trial state is admissible
        and its scaled residual is below this factor times the current one (the
        scaled norm mixes units, so strict decrease would stall good steps); steps with
        reused factors must decrease it.
    line_search : {'residual', 'projected', 'merit'}
        'residual': halve the step of a fresh Newton iteration until the scaled
        residual is below ``residual_growth`` times the current one. 'projected': the
        step length where the residual projected on the Newton direction,
        g(a) = dz . R(z + a dz) (the slope of the Lagrangian along dz, in energy units
        for every unknown), has fallen to ``line_search_ratio`` |g(0)|, by safeguarded
        regula falsi when g changes sign in (0, 1]; the full step otherwise.
        'merit': backtracking (Armijo) on the augmented Lagrangian ``L + rho/2 |c|^2``
        (`_Newton._merit_search`), above a scaled residual of 1e-4 (the residual search
        below, where the decrease of L is lost in rounding).
    snap_line_search : {'residual', 'projected', 'merit'}
        The search of the fresh iterations of an attempt once it has needed an inertia
        correction (a snap). 'merit' (default since the fifteenth session): the
        corrected iterates descend the energy on the constraints, so they head for a
        stable state rather than any equilibrium; on the library build six of the eight
        curves then end at the Gent check instead of a Newton failure, and every curve
        reaches dV >= 31.37 instead of 27.37 (docs/fe-convergence.md, "Fifteenth
        session"). 'residual': as ``line_search`` (the solver before).
    line_search_ratio : float
        Acceptance ratio of the projected search (0.8 is FEAP's and Abaqus' default).
    line_search_steps : int
        Most trial states of one projected search.
    stall_accept_tol : float or None
        None (default): a step converges only below ``residual_tol``. A number: an
        attempt that stalls or runs out of iterations after reaching a scaled residual
        below this is accepted at its best state (counted in
        ``InflationResult.timings['n_relaxed_steps']``; its residual is kept in
        ``residual_norms``). Meant for the spots where Newton cycles at 1e-5 around a
        smooth, stable path (a soft local mode at a chamber corner).
    retry_after_stall : bool
        True (default): a failed attempt from the predictor is retried once from the
        last converged state. False: not when it failed by stalling (only after
        divergence or an inadmissible state).
    retry_after_exhausted : bool
        False (default since the sixteenth session): an attempt that ran out of
        iterations is cut back at once, without the retry. These are corrected attempts
        of up to ``rescue_iterations`` at snaps near the Gent limit; in the library
        build's curves at t = 2.929 and 4 mm their retries landed in 2 of 8 cases and
        took 236 s of 1536 (docs/fe-convergence.md, "Sixteenth session"). True: the
        retry follows them too (the solver before; left out of the key).
    inertia_correction : float or None
        None: Newton uses the tangent as it is. A number d0 (default 1e-4): when a fresh
        factorisation shows more negative eigenvalues than the pressure unknowns and the
        cavity pressure (PARDISO's inertia), the displacement block's stiffness is not
        positive definite on the constraints: the iterate is past a local instability of
        the skin (a snap of the top layer at a chamber's ceiling edge, where the
        equilibrium a little further on is far from the last one). The displacement
        block's diagonal is then raised by d |diag|, d from d0 and by factors of 10 until
        the inertia is right (IPOPT's inertia correction; the next start is the last d
        over 3), and the attempt runs without the stall test, for up to
        ``rescue_iterations`` iterations. Needs PARDISO (SuperLU reports no inertia).
        Counted in ``InflationResult.timings['n_inertia_corrections']`` (the
        factorisations of shifted tangents).
    inertia_probe_every : int
        Within a run of shifted factorisations in one attempt, the unshifted tangent is
        factored first (to see whether its inertia is right again) only at every k-th
        iteration of the run; the others factor the shifted tangent straight away.
        1: at every iteration (IPOPT's rule, two factorisations per corrected
        iteration); 0: never again in that attempt.
    gent_stop_fraction : float
        Stop when ``(I1bar - 3)/Jm`` reaches this anywhere in a Gent material.
    predictor : {'secant', 'none'}
        Start of each step.
    quadrature_order : int
        Tetrahedral quadrature order (2, 5, 6 or 7: positive weights). Default 5
        (14 points per tetrahedron). The 4-point rule (order 2, the default until the
        sixth session) under-integrates the P2 elements' nonlinear stresses: P is about
        4 % lower at large volumes, and the continuation stalls at crease-like spots
        that order 5 passes (`library` t = 2.452 mm: stop at dV = 14.04 with order 2,
        the Gent limit at 32.27 with order 5; docs/fe-convergence.md).
    linear_solver : {'auto', 'pardiso', 'superlu'}
        Sparse direct solver.
    factor_precision : {'single', 'double'}
        Arithmetic of PARDISO's factorisations and solves. 'single' (default since the
        seventeenth session): MKL's single-precision factors (1.4-1.5x faster on the
        actuator's tangents), every solve refined once in double precision
        (`SymmetricSolver`; counted in ``InflationResult.timings['n_refine_steps']``).
        Residuals, energies and convergence tests are always in double precision, so
        converged states are the same to ``residual_tol``; only the Newton steps
        differ, by rounding. 'double': the solver before (left out of the key).
        SuperLU ignores it.
    reproducible : bool
        True (default since the eighteenth session): PARDISO in MKL's reproducible mode,
        so a curve repeats bit for bit from run to run and on one thread or two
        (`SymmetricSolver`). False: MKL's default, 12-18 % less time for a two-thread
        `coarse` curve, but on two threads the rounding varies from run to run, which
        near a snap can change the path and where a curve stops. Rounding only, so it
        is left out of the configuration key (as the thread count is).
    refine_stale_solves : bool
        False (default since the twenty-eighth session): only the solves with the
        current tangent's factors are refined; a chord step (or a modified Newton step)
        solves once with its stale factors, whose error against the Newton step is far
        above single precision's, so refining it towards the stale matrix's solution
        bought nothing. True: every solve refined (the solver before). The `coarse`
        curve at t = 2.9 mm takes the same iterations and factorisations either way
        (393 and 328), with 113 solves fewer refined (docs/fe-convergence.md). Rounding
        only, so it is left out of the configuration key.
    volume_scale_m3 : float or None
        Normalisation of volumes [m^3]; None: the undeformed full cavity volume.
    """

    max_volume_change: float = 60.0
    initial_increment: float = 0.05
    min_increment: float = 0.02
    max_increment: float = 0.4
    growth: float = 1.5
    cutback: float = 0.5
    easy_iterations: int = 8
    curvature_stop: float = 2.0
    reference_curvature_per_m: float = REFERENCE_CURVATURE_PER_M
    max_steps: int = 400
    residual_tol: float = 1e-6
    max_newton_iterations: int = 8
    divergence_factor: float = 1e3
    stall_iterations: int = 4
    stall_reduction: float = 0.1
    rescue_increments: tuple = (0.1, 0.2, 0.5, 1.0)
    rescue_iterations: int = 30
    rescue_line_searches: tuple = ("residual",)
    rescue_gent_limit: float | None = 0.97
    pseudo_transient_increments: tuple = ()
    pseudo_transient_damping: float = 0.01
    newton: str = "full"
    refresh_ratio: float = 0.1
    chord_below: float | None = 1e-4
    max_backtracks: int = 8
    residual_growth: float = 10.0
    line_search: str = "residual"
    snap_line_search: str = "merit"
    line_search_ratio: float = 0.8
    line_search_steps: int = 6
    stall_accept_tol: float | None = None
    retry_after_stall: bool = True
    retry_after_exhausted: bool = False
    inertia_correction: float | None = 1e-4
    inertia_probe_every: int = 1
    gent_stop_fraction: float = 0.98
    predictor: str = "secant"
    quadrature_order: int = 5
    linear_solver: str = "auto"
    factor_precision: str = "single"
    reproducible: bool = True
    refine_stale_solves: bool = False
    volume_scale_m3: float | None = None

    def parameters(self) -> dict:
        """The settings as a plain dict for configuration fingerprints. Settings added
        after libraries had been built are left out while they have the values that
        reproduce the older solver (the residual line search, no second rescue pass),
        so that those libraries' keys stay valid."""
        out = asdict(self)
        if out["line_search"] == "residual":
            del out["line_search"]
            if out["snap_line_search"] != "projected":  # then the projected search's knobs are inert
                del out["line_search_ratio"], out["line_search_steps"]
        if tuple(out["rescue_line_searches"]) == ("residual",):
            del out["rescue_line_searches"]
        if not out["pseudo_transient_increments"]:  # then its damping is inert
            del out["pseudo_transient_increments"], out["pseudo_transient_damping"]
        if out["snap_line_search"] == "residual" or out["inertia_correction"] is None:
            del out["snap_line_search"]  # the thirteenth session's solver, or inert (no corrections)
        if out["stall_accept_tol"] is None:
            del out["stall_accept_tol"]
        no_rescue = not out["rescue_increments"] and not out.get("pseudo_transient_increments")
        if out["rescue_gent_limit"] is None or no_rescue:
            del out["rescue_gent_limit"]  # the solver before, or inert
        if out["retry_after_stall"]:
            del out["retry_after_stall"]
        if out["retry_after_exhausted"]:
            del out["retry_after_exhausted"]
        if out["chord_below"] is None:
            del out["chord_below"]
        if out["inertia_correction"] is None or out["inertia_probe_every"] == 1:
            del out["inertia_probe_every"]  # 1: the correction as the thirteenth session made it
        if out["inertia_correction"] is None:
            del out["inertia_correction"]
        if out["factor_precision"] == "double":
            del out["factor_precision"]
        del out["reproducible"], out["refine_stale_solves"]  # rounding only, like the thread count
        return out

    def __post_init__(self):
        positive = ("max_volume_change", "initial_increment", "min_increment", "max_increment",
                    "residual_tol", "reference_curvature_per_m", "curvature_stop")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"InflationSettings: `{name}` must be finite and > 0, got {v!r}")
        if not self.min_increment <= self.initial_increment <= self.max_increment:
            raise ValueError("InflationSettings: need `min_increment` <= `initial_increment` <= `max_increment`")
        if not self.growth >= 1.0:
            raise ValueError(f"InflationSettings: `growth` must be >= 1, got {self.growth!r}")
        if not 0.0 < self.cutback < 1.0:
            raise ValueError(f"InflationSettings: `cutback` must lie in (0, 1), got {self.cutback!r}")
        for name in ("easy_iterations", "max_steps", "max_newton_iterations"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"InflationSettings: `{name}` must be an integer >= 1")
        if not all(isinstance(d, (int, float)) and d > 0 for d in self.rescue_increments):
            raise ValueError("InflationSettings: `rescue_increments` must be positive numbers")
        if not (self.rescue_line_searches and all(x in ("residual", "projected") for x in self.rescue_line_searches)):
            raise ValueError("InflationSettings: `rescue_line_searches` must be a non-empty sequence of "
                             "'residual' and 'projected'")
        if not all(isinstance(d, (int, float)) and d > 0 for d in self.pseudo_transient_increments):
            raise ValueError("InflationSettings: `pseudo_transient_increments` must be positive numbers")
        if not (isinstance(self.pseudo_transient_damping, (int, float)) and self.pseudo_transient_damping > 0):
            raise ValueError("InflationSettings: `pseudo_transient_damping` must be > 0")
        if not (isinstance(self.rescue_iterations, int) and self.rescue_iterations >= 1):
            raise ValueError("InflationSettings: `rescue_iterations` must be an integer >= 1")
        if not 0.0 <= self.stall_reduction < 1.0:
            raise ValueError("InflationSettings: `stall_reduction` must lie in [0, 1)")
        if not self.residual_growth >= 1.0:
            raise ValueError("InflationSettings: `residual_growth` must be >= 1")
        if not (isinstance(self.max_backtracks, int) and self.max_backtracks >= 0):
            raise ValueError("InflationSettings: `max_backtracks` must be an integer >= 0")
        if self.line_search not in _LINE_SEARCHES:
            raise ValueError(f"InflationSettings: `line_search` must be 'residual', 'projected' or 'merit', "
                             f"got {self.line_search!r}")
        if self.snap_line_search not in _LINE_SEARCHES:
            raise ValueError(f"InflationSettings: `snap_line_search` must be 'residual', 'projected' or 'merit', "
                             f"got {self.snap_line_search!r}")
        if not 0.0 < self.line_search_ratio < 1.0:
            raise ValueError("InflationSettings: `line_search_ratio` must lie in (0, 1)")
        if not (isinstance(self.line_search_steps, int) and self.line_search_steps >= 1):
            raise ValueError("InflationSettings: `line_search_steps` must be an integer >= 1")
        if self.stall_accept_tol is not None and not (
                isinstance(self.stall_accept_tol, (int, float)) and self.residual_tol <= self.stall_accept_tol < 1.0):
            raise ValueError("InflationSettings: `stall_accept_tol` must be None or in [residual_tol, 1)")
        for name in ("retry_after_stall", "retry_after_exhausted"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"InflationSettings: `{name}` must be True or False")
        g = self.rescue_gent_limit
        if g is not None and not (isinstance(g, (int, float)) and not isinstance(g, bool) and 0.0 <= g <= 1.0):
            raise ValueError(f"InflationSettings: `rescue_gent_limit` must be None or lie in [0, 1], got {g!r}")
        if not 0.0 < self.gent_stop_fraction <= 1.0:
            raise ValueError("InflationSettings: `gent_stop_fraction` must lie in (0, 1]")
        if self.newton not in ("modified", "full"):
            raise ValueError(f"InflationSettings: `newton` must be 'modified' or 'full', got {self.newton!r}")
        if self.chord_below is not None and not (
                isinstance(self.chord_below, (int, float)) and self.residual_tol < self.chord_below < 1.0):
            raise ValueError("InflationSettings: `chord_below` must be None or in (residual_tol, 1)")
        if self.inertia_correction is not None and not (
                isinstance(self.inertia_correction, (int, float)) and 0.0 < self.inertia_correction < 1.0):
            raise ValueError("InflationSettings: `inertia_correction` must be None or in (0, 1)")
        if not (isinstance(self.inertia_probe_every, int) and self.inertia_probe_every >= 0):
            raise ValueError("InflationSettings: `inertia_probe_every` must be an integer >= 0")
        if not 0.0 < self.refresh_ratio < 1.0:
            raise ValueError("InflationSettings: `refresh_ratio` must lie in (0, 1)")
        if self.predictor not in ("secant", "none"):
            raise ValueError(f"InflationSettings: `predictor` must be 'secant' or 'none', got {self.predictor!r}")
        if self.quadrature_order not in (2, 5, 6, 7):
            raise ValueError("InflationSettings: `quadrature_order` must be 2, 5, 6 or 7 (positive weights)")
        if self.linear_solver not in ("auto", "pardiso", "superlu"):
            raise ValueError("InflationSettings: `linear_solver` must be 'auto', 'pardiso' or 'superlu'")
        if self.factor_precision not in ("double", "single"):
            raise ValueError("InflationSettings: `factor_precision` must be 'double' or 'single', "
                             f"got {self.factor_precision!r}")
        for name in ("reproducible", "refine_stale_solves"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"InflationSettings: `{name}` must be True or False, got {getattr(self, name)!r}")
        if self.volume_scale_m3 is not None and not (self.volume_scale_m3 > 0):
            raise ValueError("InflationSettings: `volume_scale_m3` must be > 0 or None")


@dataclass(frozen=True, kw_only=True)
class InflationResult:
    """One inflation curve. Point 0 is the undeformed state (0, 0, 0); only converged
    states are recorded, so ``converged`` is all True (kept for the library's flags).

    Attributes
    ----------
    volume_change_m3 : ndarray, shape (n,)
        Cavity volume change of the full model [m^3].
    pressure_Pa : ndarray, shape (n,)
        Cavity gauge pressure [Pa].
    curvature_per_m : ndarray, shape (n,)
        Bending curvature of the bottom edge [1/m] (NaN without a ``bottom_edge``).
    converged : ndarray of bool, shape (n,)
    newton_iterations : ndarray of int, shape (n,)
        Newton iterations (linear solves) of each step, an abandoned first attempt
        included (0 for point 0).
    residual_norms : ndarray, shape (n,)
        Final scaled residual norm per point.
    cavity_volume_m3 : ndarray, shape (n,)
        Cavity volume of the full model [m^3].
    gent_fraction : ndarray, shape (n,)
        Largest ``(I1bar - 3)/Jm`` in the Gent materials [-].
    residual_histories : tuple of ndarray
        Scaled residual norm after each Newton iteration, per point.
    stop_reason : str
        One of `StopReason`'s strings.
    success : bool
        True for a physical stop (curvature, volume or Gent limit reached).
    message : str
        Human-readable detail of the stop.
    wall_time_s : float
    n_dofs : int
        Free unknowns of the bordered system.
    volume_factor : int
        Full-model volume over modelled volume.
    volume_scale_m3 : float
        The volume normalisation used [m^3].
    timings : dict
        Accumulated wall times [s] ('assembly', 'factor', 'solve') and counts
        (iterations, factorisations, chord iterations, anchor reuses, rescued steps).
    settings : dict
        The `InflationSettings`, as a dict.
    """

    volume_change_m3: np.ndarray
    pressure_Pa: np.ndarray
    curvature_per_m: np.ndarray
    converged: np.ndarray
    newton_iterations: np.ndarray
    residual_norms: np.ndarray
    cavity_volume_m3: np.ndarray
    gent_fraction: np.ndarray
    residual_histories: tuple
    stop_reason: str
    success: bool
    message: str
    wall_time_s: float
    n_dofs: int
    volume_factor: int
    volume_scale_m3: float
    timings: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)


def parse_overrides(items) -> dict:
    """``InflationSettings`` overrides from ``NAME=VALUE`` strings (VALUE a Python
    literal), for the benchmarks' command lines; ValueError names a bad item."""
    import ast

    known = {f.name for f in fields(InflationSettings)}
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            raise ValueError(f"expected NAME=VALUE with a Python literal, got {item!r}") from None
        if name not in known:
            raise ValueError(f"{name!r} is not an InflationSettings field")
    return out


def volume_factor_of(problem: MixedProblem) -> int:
    """Full-model cavity volume over the modelled one (see the module docstring)."""
    meta = problem.tagged.meta or {}
    if "volume_factor" in meta:
        return int(meta["volume_factor"])
    k = len(problem.symmetry_cuts_cavity)
    if meta.get("half") and k == 0:
        raise ValueError("inflate: mesh meta says half=True but no symmetry plane touches the cavity")
    return 2 ** k


class _Newton:
    """Newton iterations of one volume step, with timing counters."""

    def __init__(self, problem: MixedProblem, settings: InflationSettings, solver: SymmetricSolver):
        self.pb = problem
        self.s = settings
        self.solver = solver
        self.assembly_time_s = 0.0
        self.n_assembly = 0
        self.tangent_time_s = 0.0
        self.n_tangent = 0
        self.have_factors = False
        self.n_iterations = 0
        self.n_relaxed = 0
        self.n_pseudo_transient = 0
        pb = problem
        self.is_u = pb.free < pb.n_u
        self.is_p = (pb.free >= pb.n_u) & (pb.free < pb.pc_index)
        self.is_c = pb.free == pb.pc_index
        g_min = min(part.material.shear_modulus_Pa for part in pb.parts)
        self.force_scale = g_min * float(np.sum(pb.cav_dA))
        self.solid_volume = float(sum(np.sum(part.dx) for part in pb.parts))
        self.k_pc = int(np.flatnonzero(self.is_c)[0])
        # the last converged state, with its evaluation and factors once an attempt has
        # started from it (`anchor_at`)
        self._anchor_z = None
        self._anchor_ev = None
        self.n_anchor_reuses = 0
        self.n_chord = 0  # full-Newton iterations on the attempt's earlier factors
        # a stable state's tangent has one negative eigenvalue per constraint row
        self.n_negative_stable = int(np.sum(self.is_p) + np.sum(self.is_c))
        self.n_inertia_corrections = 0
        self.n_merit_searches = 0  # fresh iterations judged by the merit function
        self._shift = 0.0  # the last inertia correction's relative shift
        self._diagonal = None  # positions of the displacement block's diagonal in the pattern

    def anchor_at(self, z) -> None:
        """Declare ``z`` the state that retries and rescues start from (the last converged
        state).

        The tangent does not depend on the target volume, and the residual depends on it
        only in the volume equation. So the first attempt that starts from ``z`` keeps its
        evaluation and factors it, and every later attempt from the
        same object reuses both: the same iterates, without a tangent and a
        factorisation. The factors are the solver's second set (``slot=1``), of the
        same analysis, so they equal those the attempt would have computed. Full Newton
        only."""
        if z is not self._anchor_z:
            self._anchor_z, self._anchor_ev = z, None

    def release(self) -> None:
        """Free the solver's factors."""
        self.solver.release()
        self._anchor_z = self._anchor_ev = None

    def _anchored_start(self, vt, v0, s: InflationSettings):
        """`_start` at the anchor state: its kept evaluation (made the first time) with
        the volume equation of the target ``vt``, and its factors in the solver's second
        set; returns (evaluation, scaled residual, None) or, when the attempt ends at
        its start, (evaluation, residual, attempt result) as `run` would."""
        z, kept = self._anchor_z, self._anchor_ev
        ev = None
        if kept is not None:
            residual = kept.residual.copy()
            residual[self.k_pc] = -(kept.volume - vt)  # as `MixedProblem.evaluate` forms it
            pc = float(z[self.pb.pc_index])  # the Lagrangian's -p_c (V - V_t) = p_c * residual[k_pc]
            energy = kept.energy + pc * (residual[self.k_pc] - kept.residual[self.k_pc])
            ev = replace(kept, residual=residual, energy=energy)
        ev, rn, done = self._start(z, vt, v0, s, tangent=True, ev=ev)
        if done is not None:
            return ev, rn, done
        if kept is not None and self.solver.has_factors(slot=1):
            self.n_anchor_reuses += 1
            return ev, rn, None
        try:
            self.solver.factor(ev.matrix, slot=1)
        except Exception as exc:  # PARDISO errors, singular factors
            _reraise_interrupt(exc)
            self._anchor_ev = None
            return ev, rn, (False, z, ev, 1, [rn], f"factorisation failed: {exc}")
        self._anchor_ev = ev
        return ev, rn, None

    def _u_diagonal(self, K) -> np.ndarray:
        """Positions in ``K.data`` of the displacement block's diagonal (kept while the
        pattern is the same)."""
        if self._diagonal is None or self._diagonal[0] is not K.indptr:
            diag = K.indptr[:-1][self.is_u]  # every diagonal entry is stored, first in its row
            if not np.array_equal(K.indices[diag], np.flatnonzero(self.is_u)):
                raise ValueError("the tangent's diagonal is not stored first in every row")
            self._diagonal = (K.indptr, diag)
        return self._diagonal[1]

    def _factor(self, K, s: InflationSettings, probe: bool = True) -> bool:
        """Factor ``K`` (slot 0), with the inertia correction of ``s`` (see
        `InflationSettings`); returns whether the factors are of a shifted matrix.
        Without ``probe`` the unshifted ``K`` is not factored first: the first
        factorisation is the shifted one."""
        if s.inertia_correction is None:
            self.solver.factor(K)
            return False
        if probe:
            self.solver.factor(K)
            inertia = self.solver.inertia()
            if inertia is None or inertia[1] <= self.n_negative_stable:  # None: SuperLU, no inertia
                return False
        diag = self._u_diagonal(K)
        d_u = np.abs(K.data[diag])
        delta = max(s.inertia_correction, self._shift / 3.0)
        for _ in range(12):
            self.solver.factor(_diagonal_added(K, diag, delta * d_u))
            self.n_inertia_corrections += 1
            if self.solver.inertia()[1] <= self.n_negative_stable:
                break
            delta *= 10.0
        self._shift = delta
        return True

    def evaluate(self, z, vt, tangent=True):
        t0 = time.perf_counter()
        ev = self.pb.evaluate(z, vt, tangent=tangent)
        self._count(time.perf_counter() - t0, tangent)
        return ev

    def with_tangent(self, ev, z, vt):
        """``ev`` at ``z`` with its matrix (from the point data it kept, when it did)."""
        if ev.matrix is not None:
            return ev
        t0 = time.perf_counter()
        ev = self.pb.with_tangent(ev, z, vt)
        self._count(time.perf_counter() - t0, True)
        return ev

    def _count(self, dt, tangent):
        self.assembly_time_s += dt
        self.n_assembly += 1
        if tangent:
            self.tangent_time_s += dt
            self.n_tangent += 1

    def _scaled_squares(self, ev, v0) -> tuple:
        """Sums of the squared scaled residual rows: forces over ``force_scale``,
        pressure equations over the solid volume, the volume equation over ``v0``."""
        r = ev.residual
        return (float(np.sum((r[self.is_u] / self.force_scale) ** 2)),
                float(np.sum((r[self.is_p] / self.solid_volume) ** 2)),
                float(np.sum((r[self.is_c] / v0) ** 2)))

    def norm(self, ev, v0) -> float:
        """The scaled residual norm (`InflationSettings.residual_tol`)."""
        forces, pressures, volume = self._scaled_squares(ev, v0)
        return math.sqrt(forces + pressures + volume)

    def _start(self, z, vt, v0, s: InflationSettings, tangent: bool, ev=None):
        """Evaluate an attempt's start (unless its evaluation ``ev`` is given):
        (evaluation, scaled residual, None), or with the attempt's result in place of
        None when the start is inadmissible or converged."""
        if ev is None:
            ev = self.evaluate(z, vt, tangent=tangent)
        if not ev.admissible:
            return ev, math.inf, (False, z, ev, 0, [], "inadmissible start")
        rn = self.norm(ev, v0)
        if rn < s.residual_tol:
            return ev, rn, (True, z, ev, 0, [rn], "")
        return ev, rn, None

    def run(self, z, vt, v0, settings: InflationSettings | None = None):
        """Iterate from ``z`` to the target volume ``vt``; returns (ok, z, ev, its, history, msg).

        Full Newton assembles and factors the tangent at every iteration, except the
        first of an attempt from the anchor state (`anchor_at`), whose kept factors are
        that state's, and the chord steps below ``chord_below``, which solve with the
        attempt's latest factors (either set). Modified Newton keeps the last factors
        (also across steps) while the scaled residual contracts by at least
        ``refresh_ratio`` per iteration, and refreshes them otherwise (a re-solve costs
        a few percent of a factorisation, FE-NOTES.md). Trial states of the line search
        need only the residual. ``settings``
        overrides the solver's own for this attempt (the rescue's persistent ones).
        """
        s = settings or self.s
        modified = s.newton == "modified"
        refresh = not (modified and self.have_factors)
        anchored = not modified and z is self._anchor_z
        if anchored:
            ev, rn, done = self._anchored_start(vt, v0, s)
        else:
            # the first iteration's tangent comes with the start's residual (the same
            # residual either way); it is wasted only when the start has already converged
            ev, rn, done = self._start(z, vt, v0, s, tangent=refresh)
        if done is not None:
            return done
        history = [rn]
        max_its = s.max_newton_iterations * (3 if modified else 1)  # modified iterations are cheap
        best = (rn, z, ev)

        def relaxed(it, msg):
            # a stalled attempt that came close enough is accepted at its best state
            if s.stall_accept_tol is not None and best[0] < s.stall_accept_tol:
                self.n_relaxed += 1
                return True, best[1], best[2], it, history + [best[0]], ""
            return False, z, ev, it, history, msg
        slot = 0  # the factor set of this attempt's latest factorisation
        snapping = False  # an inertia correction has been needed (no stall test, more iterations)
        shifted_run = 0  # consecutive factorisations of a shifted tangent
        rho = 0.0  # the merit search's penalty on the constraints (grows only)
        it = 0
        while it < (max(max_its, s.rescue_iterations) if snapping else max_its):
            it += 1
            fresh = False
            if anchored and it == 1:  # the anchor's factors are this state's
                fresh, slot = True, 1
            elif refresh:
                evk = self.with_tangent(ev, z, vt)
                probe = (shifted_run == 0 or (s.inertia_probe_every > 0
                                              and shifted_run % s.inertia_probe_every == 0))
                try:
                    shifted = self._factor(evk.matrix, s, probe)
                except Exception as exc:  # PARDISO errors, singular factors
                    _reraise_interrupt(exc)
                    self.have_factors = False
                    return False, z, ev, it, history, f"factorisation failed: {exc}"
                self.have_factors, fresh, slot = True, True, 0
                snapping |= shifted
                shifted_run = shifted_run + 1 if shifted else 0
            elif not modified:  # a chord step
                self.n_chord += 1
            # a step on stale factors (chord, modified Newton) is as far from the Newton
            # step as the tangent has moved: refining it towards the stale matrix's
            # solution buys nothing (unless `refine_stale_solves`)
            dz = self.solver.solve(-ev.residual, slot=slot, refine=fresh or s.refine_stale_solves)
            self.n_iterations += 1
            alpha, accepted, evt, rnt, why = 1.0, False, None, np.inf, ""
            search = s.snap_line_search if snapping and s.snap_line_search != "residual" else s.line_search
            if search == "merit" and rn < _MERIT_ABOVE:
                search = "residual"  # the Lagrangian's decrease is lost in rounding there
            finite = bool(np.all(np.isfinite(dz)))
            if fresh and search == "projected" and finite:
                found = self._projected_search(z, dz, ev, vt, s)
                if found is not None:
                    alpha, zt, evt = found
                    rnt, accepted = self.norm(evt, v0), True
            elif fresh and search == "merit" and finite:
                found, why = self._merit_search(z, dz, ev, vt, v0, s, rho)
                if found is not None:
                    (alpha, zt, evt, rho, rnt), accepted = found, True
            elif finite:
                for _ in range(s.max_backtracks + 1 if fresh else 1):
                    zt, evt = self._trial(z, dz, alpha, vt)
                    if evt.admissible:
                        rnt = self.norm(evt, v0)
                        # a fresh Newton step may raise the mixed-unit residual for a
                        # while; only stale factors must show a decrease
                        bound = rn * (s.residual_growth if fresh else 1.0)
                        if rnt < bound or rnt < s.residual_tol:
                            accepted = True
                            break
                    alpha *= 0.5
            if not accepted:
                if not fresh:  # stale factors: refresh them and try again
                    refresh = True
                    continue
                detail = ("non-finite correction" if not finite else why or (  # why: the merit search's
                    "inadmissible states" if evt is None or not evt.admissible else "no decrease of the residual"))
                return relaxed(it, f"line search failed ({detail})")
            contraction = rnt / rn
            z, ev, rn = zt, evt, rnt
            history.append(rn)
            if rn < s.residual_tol:
                return True, z, ev, it, history, ""
            if rn < best[0]:
                best = (rn, z, ev)
            wandering = rn > s.divergence_factor * history[0] or (
                not snapping and it >= s.stall_iterations and rn > history[0])
            stalled = (not snapping and it >= s.stall_iterations and len(history) >= 4
                       and rn > s.stall_reduction * history[-4])
            if wandering or stalled:
                # give up early: the caller retries without the predictor (after a
                # wandering attempt) or with a smaller increment
                word = "diverging" if wandering else _STALLED
                return relaxed(it, f"{word} (scaled residual {history[0]:.2e} -> {rn:.2e})")
            if modified:
                refresh = contraction > s.refresh_ratio or alpha < 1.0
            else:  # a chord step next when close enough, unless the last one contracted poorly
                refresh = not (s.chord_below is not None and rn < s.chord_below
                               and (fresh or contraction <= s.refresh_ratio))
        return relaxed(it, _EXHAUSTED)

    def _trial(self, z, dz, a, vt):
        """The state ``z + a dz`` (on the free unknowns) and its residual-only evaluation."""
        zt = z.copy()
        zt[self.pb.free] += a * dz
        return zt, self.evaluate(zt, vt, tangent=False)

    def _merit_search(self, z, dz, ev, vt, v0, s, rho):
        """Backtracking (Armijo) on the augmented Lagrangian phi = L + rho/2 |c|^2.

        ``c`` are the constraint rows of the residual (pressure equations over the solid
        volume, volume equation over the cavity volume). The step satisfies their
        linearisation, so phi'(0) = R . dz - rho |c|^2; rho is raised (to 2 R . dz / |c|^2)
        when that is not negative. With factors of correct inertia (the reduced Hessian
        positive definite) dz then descends phi, so the iterates head for a minimum of the
        energy on the constraints, a stable state, not for any equilibrium. Returns
        ((a, z_a, evaluation, rho, its scaled residual), "") or (None, the reason) when no
        admissible trial decreases phi enough. rho only grows within an attempt; where |c|
        is tiny it can grow large, and phi then mostly measures the constraints."""
        self.n_merit_searches += 1
        _, pressures, volume = self._scaled_squares(ev, v0)
        c2 = pressures + volume
        g0 = _dot(ev.residual, dz)
        if g0 > 0.0 and c2 > 0.0:
            rho = max(rho, 2.0 * g0 / c2)
        slope = g0 - rho * c2
        if not slope < 0.0:
            return None, "not a descent direction of the merit function"
        phi0 = ev.energy + 0.5 * rho * c2
        a, admissible = 1.0, False
        for _ in range(s.max_backtracks + 1):
            zt, evt = self._trial(z, dz, a, vt)
            if evt.admissible:
                admissible = True
                forces, pressures, volume = self._scaled_squares(evt, v0)
                phi = evt.energy + 0.5 * rho * (pressures + volume)
                rnt = math.sqrt(forces + pressures + volume)  # = self.norm(evt, v0)
                if phi <= phi0 + 1e-4 * a * slope or rnt < s.residual_tol:
                    return (a, zt, evt, rho, rnt), ""
            a *= 0.5
        return None, "no decrease of the merit function" if admissible else "inadmissible states"

    def _projected_search(self, z, dz, ev, vt, s):
        """Step length along ``dz`` by the projected residual g(a) = dz . R(z + a dz).

        The longest admissible step a_1 <= 1 (halving from 1) is taken unless g changes
        sign between 0 and a_1 with |g(a_1)| > ``line_search_ratio`` |g(0)|, i.e. unless
        the step overshoots the stationary point of the Lagrangian along dz; then the
        sign change is bracketed by regula falsi (Illinois variant, each trial kept
        inside the middle 80 % of the bracket). Returns (a, z_a, evaluation) or None.
        """
        a_hi = 1.0
        for _ in range(s.max_backtracks + 1):
            zt, evt = self._trial(z, dz, a_hi, vt)
            if evt.admissible:
                break
            a_hi *= 0.5
        else:
            return None
        g0 = _dot(dz, ev.residual)
        g_hi = _dot(dz, evt.residual)
        if g0 == 0.0 or g_hi * g0 > 0 or abs(g_hi) <= s.line_search_ratio * abs(g0):
            return a_hi, zt, evt
        a_lo, g_lo, side = 0.0, g0, 0
        best = (a_hi, zt, evt)
        for _ in range(s.line_search_steps):
            a = a_hi - g_hi * (a_hi - a_lo) / (g_hi - g_lo)
            width = a_hi - a_lo
            a = min(max(a, a_lo + 0.1 * width), a_hi - 0.1 * width)
            zt, evt = self._trial(z, dz, a, vt)
            if not evt.admissible:
                a_hi, g_hi = a, g_hi  # shrink from above; keep the sign information
                continue
            g = _dot(dz, evt.residual)
            best = (a, zt, evt)
            if abs(g) <= s.line_search_ratio * abs(g0):
                break
            if g * g_hi > 0:  # same side as the upper end: move it
                a_hi, g_hi = a, g
                if side == 1:
                    g_lo *= 0.5
                side = 1
            else:
                a_lo, g_lo = a, g
                if side == -1:
                    g_hi *= 0.5
                side = -1
        return best


    def relax(self, z, vt, v0, iterations: int, damping: float):
        """Pseudo-transient continuation to the target volume ``vt`` from ``z``.

        Each iteration solves (K + c D) dz = -R, with D the displacement block's
        diagonal at the start (absolute values; the pressure and volume rows are
        left as they are, so the linearised constraints hold at every iteration),
        and takes the whole step (halved only while inadmissible). The damping follows
        the residual (switched evolution relaxation): c <- c min(|R_new| / |R|, 10),
        so it fades to a Newton iteration as the residual falls, and grows again
        when it rises. The iterates follow a damped path instead of Newton's tangent
        jumps; near a crease-like spot that pure Newton attempts cannot pass, this
        lands in the equilibrium a little further on in some of the cases where
        Newton wanders (docs/fe-convergence.md). A converged state is exact: the
        residual is not changed. Returns (ok, z, ev, its, history, msg).
        """
        s, pb = self.s, self.pb
        ev, rn, done = self._start(z, vt, v0, s, tangent=True)
        if done is not None:
            return done
        history = [rn]
        diag = self._u_diagonal(ev.matrix)
        d_u = np.abs(ev.matrix.data[diag])
        c = float(damping)
        for it in range(1, iterations + 1):
            try:
                self.solver.factor(_diagonal_added(ev.matrix, diag, c * d_u))
            except Exception as exc:
                _reraise_interrupt(exc)
                self.have_factors = False
                return False, z, ev, it, history, f"factorisation failed: {exc}"
            self.have_factors = False  # the factors are of the damped matrix
            dz = self.solver.solve(-ev.residual)
            self.n_iterations += 1
            if not np.all(np.isfinite(dz)):
                return False, z, ev, it, history, "non-finite correction"
            alpha = 1.0
            for _ in range(s.max_backtracks + 1):
                zt = z.copy()
                zt[pb.free] += alpha * dz
                evt = self.evaluate(zt, vt, tangent=True)
                if evt.admissible:
                    break
                alpha *= 0.5
            else:
                return False, z, ev, it, history, "inadmissible states"
            rnt = self.norm(evt, v0)
            c = max(c, damping) * 4.0 if alpha < 1.0 else c * min(rnt / rn, 10.0)
            z, ev, rn = zt, evt, rnt
            history.append(rn)
            if rn < s.residual_tol:
                return True, z, ev, it, history, ""
            if rn > s.divergence_factor * history[0]:
                return False, z, ev, it, history, f"diverging (scaled residual {history[0]:.2e} -> {rn:.2e})"
        return False, z, ev, iterations, history, "no convergence in rescue_iterations"


def _diagonal_added(K: sp.csr_matrix, positions: np.ndarray, values: np.ndarray) -> sp.csr_matrix:
    """``K`` with ``values`` added at ``positions`` of its data: the values copied, the
    index arrays shared (PARDISO keeps its analysis of them)."""
    A = sp.csr_matrix((K.data.copy(), K.indices, K.indptr), shape=K.shape, copy=False)
    A.has_canonical_format = True
    A.data[positions] += values
    return A


def _safely(newton: _Newton, attempt, z, *args):
    """``attempt(z, *args)`` (`_Newton.run` or `_Newton.relax`), with any numerical
    exception turned into a failed attempt."""
    try:
        return attempt(z, *args)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError, MemoryError) as exc:
        newton.have_factors = False
        return False, z, None, 0, [], f"{type(exc).__name__}: {exc}"


def _guarded(newton: _Newton, z, vt, v0, settings: InflationSettings | None = None):
    """`_Newton.run`, with any numerical exception turned into a failed attempt."""
    return _safely(newton, newton.run, z, vt, v0, settings)


def _rescue(newton: _Newton, z0, dv_prev: float, target_volume, v0, pseudo_transient: bool = False):
    """Last attempts before a continuation stops for a too small increment.

    At a crease-like local instability Newton oscillates for any small increment, but
    the equilibrium a little further on exists and Newton reaches it from the last
    converged state when given enough iterations (on the coarse t = 4 mm actuator at
    dV = 6.92: 14 iterations for an increment of 0.1; none converged within 8, nor with
    a strictly decreasing residual). So each of ``rescue_increments`` is tried from
    ``z0`` with ``rescue_iterations`` iterations and no stall test. The path inside
    that increment is not traced (the curve is interpolated across it).

    With ``pseudo_transient``, the second pass: `_Newton.relax` at each of
    ``pseudo_transient_increments`` instead.

    Returns (z, evaluation, iterations, residual history, dV) or None.
    """
    s = newton.s
    if pseudo_transient:
        passes = [(s.pseudo_transient_increments,
                   lambda vt: _safely(newton, newton.relax, z0, vt, v0, s.rescue_iterations,
                                      s.pseudo_transient_damping))]
    else:  # whether an attempt lands is close to chance: vary the search
        passes = []
        for search in s.rescue_line_searches:
            persistent = replace(s, max_newton_iterations=s.rescue_iterations, stall_iterations=s.rescue_iterations,
                                 stall_reduction=0.0, line_search=search)
            passes.append((s.rescue_increments, lambda vt, p=persistent: _guarded(newton, z0, vt, v0, p)))
    its_total = 0
    for increments, attempt in passes:
        for d in increments:
            dv = min(dv_prev + d, s.max_volume_change)
            if dv <= dv_prev:
                break
            ok, zn, ev, its, hist, _ = attempt(target_volume(dv))
            its_total += its
            if ok:
                newton.n_pseudo_transient += bool(pseudo_transient)
                return zn, ev, its_total, hist, dv
    return None


def _curvature(problem: MixedProblem, z: np.ndarray) -> float:
    edges = problem.tagged.edges
    if "bottom_edge" not in edges:
        return float("nan")
    idx = np.asarray(edges["bottom_edge"])
    U = problem.nodal_displacement(z)
    x = problem.X[:, idx] + U[idx].T
    return fit_circle_curvature(x[0], x[2])


def inflate(tagged_mesh, materials: dict, settings: InflationSettings | None = None, progress=None,
            on_step=None) -> InflationResult:
    """Inflate a tagged mesh under volume control, from zero volume change up.

    Parameters
    ----------
    tagged_mesh : TaggedMesh
        Regions: the subdomains named in ``materials``, boundary ``cavity``, optional
        ``clamp``, symmetry planes (``tagged_mesh.symmetry``), optional edge
        ``bottom_edge`` (curvature).
    materials : dict[str, Gent or NeoHookean]
        Material per subdomain name.
    settings : InflationSettings, optional
    progress : callable, optional
        Called with a dict after each converged step (keys ``step``, ``dV``,
        ``volume_change_m3``, ``pressure_Pa``, ``K``, ``iterations``, ``increment``).
    on_step : callable, optional
        ``on_step(problem, z, info)`` after each converged step, including point 0
        (for writing deformed shapes).

    Returns
    -------
    InflationResult
    """
    t_start = time.perf_counter()
    s = settings or InflationSettings()
    pb = MixedProblem(tagged_mesh, materials, intorder=s.quadrature_order)
    factor = volume_factor_of(pb)
    solver = SymmetricSolver(s.linear_solver, precision=s.factor_precision, reproducible=s.reproducible)
    newton = _Newton(pb, s, solver)

    z = pb.zero_state()
    v_model0 = pb.cavity_volume(z)
    if not v_model0 > 0:
        raise ValueError(f"inflate: the undeformed cavity volume is {v_model0!r} m^3; "
                         "the 'cavity' facets must enclose a volume with normals pointing into it")
    scale = s.volume_scale_m3 or factor * v_model0
    kref = s.reference_curvature_per_m
    k_stop_active = "bottom_edge" in tagged_mesh.edges

    def target_volume(dv: float) -> float:
        """Modelled cavity volume [m^3] at the normalised (full-model) volume change dv."""
        return v_model0 + dv * scale / factor

    rec = dict(dv=[0.0], p=[0.0], kappa=[_curvature(pb, z) if k_stop_active else float("nan")],
               its=[0], res=[0.0], vol=[factor * v_model0], gent=[0.0], hist=[np.zeros(0)])
    if on_step is not None:
        on_step(pb, z, dict(step=0, dV=0.0, pressure_Pa=0.0, K=0.0))
    history_z = [z.copy()]
    history_dv = [0.0]
    inc = s.initial_increment
    n_rescued = 0
    reason, message = StopReason.MAX_STEPS, f"stopped after max_steps = {s.max_steps} steps"
    step = 0
    while step < s.max_steps:
        dv_prev = history_dv[-1]
        dv_new = min(dv_prev + inc, s.max_volume_change)
        vt = target_volume(dv_new)
        # predictor
        z0 = history_z[-1]
        newton.anchor_at(z0)  # retries and rescues start here
        if s.predictor == "secant" and len(history_z) >= 2:
            ratio = (dv_new - dv_prev) / (history_dv[-1] - history_dv[-2])
            zp = z0 + ratio * (z0 - history_z[-2])  # an inadmissible zp fails at once
        else:
            zp = z0
        ok, zn, ev, its, hist, msg = _guarded(newton, zp, vt, v_model0)
        retry = ((s.retry_after_stall or not msg.startswith(_STALLED))
                 and (s.retry_after_exhausted or msg != _EXHAUSTED))
        if not ok and zp is not z0 and retry:  # retry once from the last converged state
            ok, zn, ev, its2, hist, msg = _guarded(newton, z0, vt, v_model0)
            its += its2
        if not ok:
            inc *= s.cutback
            if inc >= s.min_increment:
                continue
            rescue = None
            if s.rescue_gent_limit is not None and rec["gent"][-1] >= s.rescue_gent_limit:
                msg += f"; no rescue at (I1bar-3)/Jm >= rescue_gent_limit = {s.rescue_gent_limit}"
            else:
                rescue = _rescue(newton, z0, dv_prev, target_volume, v_model0)
                if rescue is None and s.pseudo_transient_increments:
                    rescue = _rescue(newton, z0, dv_prev, target_volume, v_model0, pseudo_transient=True)
            if rescue is None:
                if rec["gent"][-1] > 0.8 * s.gent_stop_fraction:
                    reason = StopReason.GENT_LIMIT
                    message = (f"Newton failed near the Gent limit ((I1bar-3)/Jm = {rec['gent'][-1]:.3f}) "
                               f"at dV = {dv_prev:.4g}: {msg}")
                else:
                    reason = StopReason.INCREMENT_TOO_SMALL
                    message = f"increment below min_increment at dV = {dv_prev:.4g}: {msg}"
                break
            zn, ev, its, hist, dv_new = rescue
            n_rescued += 1
            inc = dv_new - dv_prev
        step += 1
        z = zn
        pc = float(z[pb.pc_index])
        kappa = _curvature(pb, z) if k_stop_active else float("nan")
        rec["dv"].append(dv_new)
        rec["p"].append(pc)
        rec["kappa"].append(kappa)
        rec["its"].append(its)
        rec["res"].append(hist[-1])
        rec["vol"].append(factor * ev.volume)
        rec["gent"].append(ev.gent_fraction)
        rec["hist"].append(np.asarray(hist[1:]))
        history_z = [history_z[-1], z.copy()]
        history_dv = [history_dv[-1], dv_new]
        info = dict(step=step, dV=dv_new, volume_change_m3=dv_new * scale, pressure_Pa=pc,
                    K=kappa / kref, iterations=its, increment=inc)
        if progress is not None:
            progress(info)
        if on_step is not None:
            on_step(pb, z, info)
        if k_stop_active and kappa / kref >= s.curvature_stop:
            reason, message = StopReason.CURVATURE_REACHED, f"K = {kappa / kref:.4g} >= {s.curvature_stop}"
            break
        if ev.gent_fraction >= s.gent_stop_fraction:
            reason = StopReason.GENT_LIMIT
            message = f"(I1bar-3)/Jm = {ev.gent_fraction:.4f} >= {s.gent_stop_fraction}"
            break
        if dv_new >= s.max_volume_change * (1 - 1e-12):
            reason, message = StopReason.MAX_VOLUME, f"dV = {dv_new:.4g} reached max_volume_change"
            break
        if its <= s.easy_iterations:
            inc = min(inc * s.growth, s.max_increment)
        elif its > 2 * s.easy_iterations:
            inc = max(inc * s.cutback, s.min_increment)  # a hard step: take smaller ones
    newton.release()
    n = len(rec["dv"])
    timings = dict(assembly_s=newton.assembly_time_s, n_assembly=newton.n_assembly,
                   tangent_assembly_s=newton.tangent_time_s, n_tangent_assembly=newton.n_tangent,
                   factor_s=solver.factor_time_s, n_factor=solver.n_factor,
                   solve_s=solver.solve_time_s, n_solve=solver.n_solve, n_refine_steps=solver.n_refine,
                   n_anchor_reuses=newton.n_anchor_reuses, n_chord_iterations=newton.n_chord,
                   newton_iterations=newton.n_iterations, n_rescued_steps=n_rescued,
                   n_relaxed_steps=newton.n_relaxed, n_inertia_corrections=newton.n_inertia_corrections,
                   n_merit_searches=newton.n_merit_searches,
                   n_pseudo_transient_steps=newton.n_pseudo_transient,
                   linear_solver=solver.backend)
    return InflationResult(
        volume_change_m3=np.asarray(rec["dv"]) * scale,
        pressure_Pa=np.asarray(rec["p"]),
        curvature_per_m=np.asarray(rec["kappa"]),
        converged=np.ones(n, dtype=bool),
        newton_iterations=np.asarray(rec["its"], dtype=int),
        residual_norms=np.asarray(rec["res"]),
        cavity_volume_m3=np.asarray(rec["vol"]),
        gent_fraction=np.asarray(rec["gent"]),
        residual_histories=tuple(rec["hist"]),
        stop_reason=reason,
        success=reason in StopReason.SUCCESSFUL,
        message=message,
        wall_time_s=time.perf_counter() - t_start,
        n_dofs=pb.n_free,
        volume_factor=factor,
        volume_scale_m3=float(scale),
        timings=timings,
        settings=asdict(s),
    )
