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

The settings are in `actuator_fe.inflation_settings`, the Newton iterations of one step
in `actuator_fe.newton`; this module holds the continuation and its result.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from actuator_fe.assembly import MixedProblem
from actuator_fe.curvature import fit_circle_curvature
from actuator_fe.inflation_settings import REFERENCE_CURVATURE_PER_M, InflationSettings, parse_overrides
from actuator_fe.linsolve import SymmetricSolver
from actuator_fe.newton import _EXHAUSTED, _STALLED, _guarded, _Newton, _safely

__all__ = ["inflate", "InflationSettings", "InflationResult", "StopReason", "REFERENCE_CURVATURE_PER_M",
           "parse_overrides"]


class StopReason:
    """Why a continuation stopped (the strings stored in `InflationResult.stop_reason`)."""

    CURVATURE_REACHED = "curvature_reached"
    MAX_VOLUME = "max_volume_reached"
    GENT_LIMIT = "gent_limit"
    MAX_STEPS = "max_steps"
    INCREMENT_TOO_SMALL = "increment_below_minimum"
    SUCCESSFUL = (CURVATURE_REACHED, MAX_VOLUME, GENT_LIMIT)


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


def volume_factor_of(problem: MixedProblem) -> int:
    """Full-model cavity volume over the modelled one (see the module docstring)."""
    meta = problem.tagged.meta or {}
    if "volume_factor" in meta:
        return int(meta["volume_factor"])
    k = len(problem.symmetry_cuts_cavity)
    if meta.get("half") and k == 0:
        raise ValueError("inflate: mesh meta says half=True but no symmetry plane touches the cavity")
    return 2 ** k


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
