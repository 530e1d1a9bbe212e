"""Reference path: one network at a time with scipy's ``solve_ivp``.

LSODA (the paper's integrator) or an implicit method (BDF, Radau) with the analytic
Jacobian, integrated piecewise between the input schedule's jumps. The actuator laws are
evaluated through the library's own ``CurveSet`` methods (``strict=False`` plus the range
check), independently of the compiled kernel of the fast path, so comparing the two
checks both. Optional extras the fast path does not have: the inertial tube law of
Eq. S13 (tube flows become states) and the integrated volume through every tube.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .errors import NetworkInputError
from .fluid import AIR, T_MAX_S, Fluid, inertia_parameter
from .graph import Topology
from .response import Response
from .schedule import PulseSchedule, output_times
from .tube_laws import PAPER_MINOR_LOSSES, MinorLosses, tube_coefficients

METHODS = ("LSODA", "BDF", "Radau")


class _Laws:
    """P(dV), dP/d dV and K(dV) of the actuators with the library's range handling.

    Inside [-tol, dV_max] this is exactly the CurveSet; beyond it the value is continued
    linearly with the end slope (so an integrator stepping slightly outside stays well
    posed) and the range check after each piece marks the system infeasible.
    """

    def __init__(self, curves):
        self.curves = curves
        self.lo = -_negative_tolerance()
        self.hi = np.asarray(curves.dV_max, float)

    def pressure(self, dV):
        """P and dP/d dV at dV (shape (..., n_act))."""
        x = np.clip(dV, self.lo, self.hi)
        slope = self.curves.pressure_slope(x, strict=False)
        return self.curves.pressure(x, strict=False) + slope * (dV - x), slope

    def pressure_value(self, dV):
        """P alone (the right-hand side needs no slope inside the range)."""
        x = np.clip(dV, self.lo, self.hi)
        P = self.curves.pressure(x, strict=False)
        if np.any(x != dV):
            P = P + self.curves.pressure_slope(x, strict=False) * (dV - x)
        return P

    def curvature(self, dV):
        return self.curves.curvature(np.clip(dV, self.lo, self.hi), strict=False)

    def in_range(self, dV):
        return (dV >= self.lo) & (dV <= self.hi)


def _negative_tolerance():
    from actuator_fe.interpolation import NEGATIVE_DV_TOLERANCE
    return NEGATIVE_DV_TOLERANCE


def solve_reference(curves, topology: Topology, *, conductance=None, tube_length_m=None,
                    tube_radius_m=None, tube_law: str = "xi", schedule: PulseSchedule,
                    t_end: float = 1.0, n_out: int = 1001, T_out=None, method: str = "LSODA",
                    rtol: float = 1e-8, atol: float = 1e-11, inertia: bool = False,
                    track_volumes: bool = False, fluid: Fluid = AIR,
                    t_max_s: float = T_MAX_S, losses: MinorLosses = PAPER_MINOR_LOSSES,
                    coefficients=None,
                    first_step: float | None = None) -> Response:
    """Integrate one network with ``scipy.integrate.solve_ivp``.

    Parameters
    ----------
    curves : CurveSet, shape (n_act,)
        Actuator laws from ``ActuatorInterpolator.curves(thickness_m)``.
    topology : Topology
    conductance : array_like, shape (n_tube,), optional
        Normalised xi per tube for ``tube_law="xi"``.
    tube_length_m, tube_radius_m : array_like, shape (n_tube,), optional
        Tube length and radius [m] (``"poiseuille"`` and the minor-loss laws; the radius is
        also needed with ``inertia=True``).
    tube_law : {"xi", "poiseuille", "minor-loss", "minor-loss-printed"}
    schedule : PulseSchedule
        One system.
    t_end : float
        Horizon [-].
    n_out : int
        Uniform output times in [0, t_end] (ignored with ``T_out``).
    T_out : array_like, shape (n_T,), optional
        Explicit increasing output times from 0 to t_end.
    method : {"LSODA", "BDF", "Radau"}
        solve_ivp method; every method gets the analytic Jacobian.
    rtol, atol : float
        solve_ivp tolerances.
    inertia : bool
        Use the inertial tube law (Eq. S13): ``eps dQ/dT = xi(Q) dP - Q`` with
        ``eps = R^2 rho / (8 mu t_max)``, Q(0) = 0, tube flows as states.
    track_volumes : bool
        Also integrate the volume through every tube (``Response.tube_volume``).
    fluid, t_max_s, losses
        Fluid, response time [s], minor-loss coefficients.
    first_step : float, optional
        Initial step of every piece (default: the solver's choice).
    coefficients : (array_like, array_like), optional
        Precomputed ``(xi0, beta)`` of :func:`~network.tube_laws.tube_coefficients` per
        tube (mixed laws); overrides ``tube_law`` and the tube parameters.

    Returns
    -------
    Response
    """
    if method not in METHODS:
        raise NetworkInputError(f"`method` must be one of {METHODS}, got {method!r}.")
    if schedule.n_sys != 1:
        raise NetworkInputError("solve_reference integrates one system: `schedule` must have n_sys = 1.")
    n_act, n_tube = topology.n_act, topology.n_tube
    if coefficients is not None:  # per-tube laws already reduced to (xi0, beta)
        xi0, beta = (np.asarray(c, float) for c in coefficients)
    else:
        xi0, beta = tube_coefficients(tube_law, conductance=conductance,
                                      length_m=tube_length_m, radius_m=tube_radius_m,
                                      fluid=fluid, t_max_s=t_max_s, losses=losses)
    xi0 = np.broadcast_to(xi0, (n_tube,)).astype(float)
    beta = np.broadcast_to(beta, (n_tube,)).astype(float)
    if np.shape(curves.dV_max) != (n_act,):
        raise NetworkInputError(f"curves must have shape (n_act,) = ({n_act},), got {np.shape(curves.dV_max)}.")
    eps = None
    if inertia:
        if tube_radius_m is None:
            raise NetworkInputError("the inertial tube law needs `tube_radius_m` for eps = R^2 rho / (8 mu t_max).")
        eps = np.broadcast_to(inertia_parameter(np.asarray(tube_radius_m, float), fluid, t_max_s),
                              (n_tube,)).astype(float)
    T = output_times(t_end, n_out, T_out)
    laws = _Laws(curves)
    A = topology.incidence                     # (n_act, n_tube)
    src = topology.source_sign                 # (n_tube,)
    n_q = n_tube if inertia else 0
    n_w = n_tube if track_volumes else 0
    n_y = n_act + n_q + n_w

    def flows(dV, p_in, slopes=True):
        P, dPdV = laws.pressure(dV) if slopes else (laws.pressure_value(dV), None)
        drop = src * p_in - A.T @ P
        root = np.sqrt(1.0 + 4.0 * beta * xi0 * np.abs(drop))
        return P, dPdV, drop, 2.0 * xi0 * drop / (1.0 + root), xi0 / root

    def make(p_in):
        def fun(_t, y):
            dV = y[:n_act]
            P, _, drop, q, _ = flows(dV, p_in, slopes=False)
            out = np.empty(n_y)
            if inertia:
                Q = y[n_act:n_act + n_tube]
                out[:n_act] = A @ Q
                out[n_act:n_act + n_tube] = (xi0 * drop / (1.0 + beta * np.abs(Q)) - Q) / eps
                q = Q
            else:
                out[:n_act] = A @ q
            if n_w:
                out[n_act + n_q:] = q
            return out

        def jac(_t, y):
            dV = y[:n_act]
            P, dPdV, drop, q, g = flows(dV, p_in)
            Jm = np.zeros((n_y, n_y))
            # d(drop)/d(dV) = -A.T diag(dPdV)
            ddrop = -A.T * dPdV[None, :]
            if inertia:
                Q = y[n_act:n_act + n_tube]
                denom = 1.0 + beta * np.abs(Q)
                Jm[:n_act, n_act:n_act + n_tube] = A
                Jm[n_act:n_act + n_tube, :n_act] = (xi0 / denom / eps)[:, None] * ddrop
                dq = -xi0 * drop * beta * np.sign(Q) / denom**2
                Jm[n_act:n_act + n_tube, n_act:n_act + n_tube] = np.diag((dq - 1.0) / eps)
                if n_w:
                    Jm[n_act + n_q:, n_act:n_act + n_tube] = np.eye(n_tube)
            else:
                dQ = g[:, None] * ddrop           # (n_tube, n_act)
                Jm[:n_act, :n_act] = A @ dQ
                if n_w:
                    Jm[n_act + n_q:, :n_act] = dQ
            return Jm
        return fun, jac

    Y = np.full((T.size, n_y), np.nan)
    P_in = np.full(T.size, np.nan)
    y = np.zeros(n_y)
    ok, message = True, "ok"
    stats = {"nfev": 0, "njev": 0, "nlu": 0, "n_pieces": 0}
    pieces = schedule.intervals(0, T[-1])
    # A terminal event well outside the library's range (a tenth of its width beyond
    # either end): a run-away state (a huge pressure or tube) stops at once instead of
    # being integrated to the piece's end on the continued laws. Inside that margin the
    # range check after each piece decides, as before, so in-range results are unchanged.
    margin = 0.1 * (laws.hi - laws.lo)

    def runaway(t, y):
        d = y[:n_act]
        return float(np.min(np.minimum(laws.hi + margin - d, d - (laws.lo - margin))))
    runaway.terminal = True
    for k, (a, b, level) in enumerate(pieces):
        last = k == len(pieces) - 1
        mask = (T >= a) & ((T <= b) if last else (T < b))
        fun, jac = make(level)
        kwargs = {} if first_step is None else {"first_step": min(first_step, b - a)}
        t_eval = T[mask]
        if t_eval.size == 0 or t_eval[-1] != b:
            t_eval = np.append(t_eval, b)      # the piece's end state starts the next piece
        sol = solve_ivp(fun, (a, b), y, method=method, t_eval=t_eval, rtol=rtol, atol=atol,
                        jac=jac, events=runaway, **kwargs)
        stats["nfev"] += int(sol.nfev)
        stats["njev"] += int(sol.njev)
        stats["nlu"] += int(sol.nlu)
        stats["n_pieces"] += 1
        idx = np.nonzero(mask)[0][:sol.y.shape[1]]
        Y[idx] = sol.y.T[:idx.size]
        y_end = sol.y[:, -1] if sol.t.size else y
        P_in[idx] = level
        left = None  # (T, state) where an actuator left the library's range
        if sol.status not in (0, 1):
            ok, message = False, f"solve_ivp ({method}) failed at T = {sol.t[-1]:.6g}: {sol.message}"
            break
        inside = np.all(laws.in_range(Y[idx][:, :n_act]), axis=1)
        if not inside.all():  # the first output sample outside the range
            left = T[idx][np.argmin(inside)], Y[idx][np.argmin(inside), :n_act]
        elif sol.status == 1:  # the run-away event, between output samples
            left = float(sol.t_events[0][0]), sol.y_events[0][0][:n_act]
        elif not np.all(laws.in_range(y_end[:n_act])):
            left = b, y_end[:n_act]
        else:
            y = y_end
        if left is not None:
            t_bad, state = left
            j = int(np.argmin(np.minimum(laws.hi - state, state - laws.lo)))  # the one furthest out
            ok, message = False, (f"left the library's dV range at T <= {t_bad:.6g} "
                                  f"(t = {t_bad * t_max_s:.4g} s; actuator {topology.actuators[j]}, "
                                  f"valid dV in [{laws.lo:g}, {laws.hi[j]:.4g}])")
            Y[T >= t_bad] = np.nan
            P_in[T >= t_bad] = np.nan
            break
    dV = Y[:, :n_act]
    finite = np.isfinite(dV).all(axis=1)
    P = np.full_like(dV, np.nan)
    K = np.full_like(dV, np.nan)
    Q = np.full((T.size, n_tube), np.nan)
    if finite.any():
        P[finite] = laws.pressure(dV[finite])[0]
        K[finite] = laws.curvature(dV[finite])
        if inertia:
            Q[finite] = Y[finite, n_act:n_act + n_tube]
        else:
            drop = src[None, :] * P_in[finite, None] - P[finite] @ A
            root = np.sqrt(1.0 + 4.0 * beta * xi0 * np.abs(drop))
            Q[finite] = 2.0 * xi0 * drop / (1.0 + root)
    return Response(T=T, dV=dV, P=P, K=K, Q=Q, P_in=P_in, ok=ok, message=message,
                    actuator_names=topology.actuators, tube_names=topology.tube_names,
                    t_max_s=t_max_s, tube_volume=Y[:, n_act + n_q:] if n_w else None,
                    Q_state=inertia, stats=stats)
