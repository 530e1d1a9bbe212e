"""The settings of a volume-controlled inflation (`InflationSettings`): tolerances,
continuation and Newton controls, the linear solver's options, and which of them make
up a library's configuration key. `actuator_fe.solver` uses them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

__all__ = ["InflationSettings", "parse_overrides", "REFERENCE_CURVATURE_PER_M"]

_LINE_SEARCHES = ("residual", "projected", "merit")

#: kappa_ref = pi / l with l = 75 mm [1/m] (SPEC.md section 4).
REFERENCE_CURVATURE_PER_M = math.pi / 0.075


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
