"""Fast path: a whole batch of networks (a CMA-ES population) in one compiled call.

Every system of the batch shares one topology; thicknesses (through the CurveSet), tube
coefficients and input schedules differ per system. The integrator is the compiled
Rosenbrock kernel of :mod:`network.kernel`; its choice over a vectorised NumPy integrator
is argued with measurements in ``bench/bench_network.py`` and the issue notes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from actuator_fe.interpolation import NEGATIVE_DV_TOLERANCE

from .errors import NetworkInputError
from .fluid import AIR, T_MAX_S, Fluid
from .graph import Topology
from .kernel import (STATUS_MAXSTEPS, STATUS_OK, STATUS_RANGE, STATUS_STEP, HAVE_NUMBA,
                     integrate_batch)
from .response import Response, Summary, summarize
from .schedule import PulseSchedule, output_times
from .tube_laws import PAPER_MINOR_LOSSES, MinorLosses, tube_coefficients

__all__ = ["BatchResponse", "simulate_batch", "summarize", "Summary", "HAVE_NUMBA"]


@dataclass(frozen=True, kw_only=True)
class BatchResponse:
    """Responses of a batch of systems on a common time grid.

    Attributes
    ----------
    T : ndarray, shape (n_T,)
        Normalised time [-].
    dV, P, K : ndarray, shape (n_sys, n_T, n_act)
        Normalised volume change, pressure, curvature [-]; NaN after a system stopped.
    Q : ndarray, shape (n_sys, n_T, n_tube)
        Normalised tube flows [-], positive from each tube's first node.
    P_in : ndarray, shape (n_sys, n_T)
        Normalised input pressure [-].
    ok : ndarray of bool, shape (n_sys,)
        False when the system left the library's range or the integration failed.
    message : ndarray of str, shape (n_sys,)
        "ok" or the reason.
    n_steps, n_rejected : ndarray of int, shape (n_sys,)
        Accepted and rejected steps.
    topology : Topology
    t_max_s : float
        Response time [s].
    """

    T: np.ndarray
    dV: np.ndarray
    P: np.ndarray
    K: np.ndarray
    Q: np.ndarray
    P_in: np.ndarray
    ok: np.ndarray
    message: np.ndarray
    n_steps: np.ndarray
    n_rejected: np.ndarray
    topology: Topology
    t_max_s: float = T_MAX_S

    def __post_init__(self):
        n_sys, n_T = np.shape(self.dV)[0], np.shape(self.T)[0]
        for key, width in (("dV", self.topology.n_act), ("P", self.topology.n_act),
                           ("K", self.topology.n_act), ("Q", self.topology.n_tube)):
            if np.shape(getattr(self, key)) != (n_sys, n_T, width):
                raise NetworkInputError(f"BatchResponse `{key}` must have shape "
                                        f"({n_sys}, {n_T}, {width}).")
        for key in ("ok", "message", "n_steps", "n_rejected"):
            if np.shape(getattr(self, key)) != (n_sys,):
                raise NetworkInputError(f"BatchResponse `{key}` must have shape ({n_sys},).")

    @property
    def n_sys(self) -> int:
        return self.dV.shape[0]

    def system(self, index: int) -> Response:
        """The :class:`~network.response.Response` of one system."""
        return Response(T=self.T, dV=self.dV[index], P=self.P[index], K=self.K[index],
                        Q=self.Q[index], P_in=self.P_in[index], ok=bool(self.ok[index]),
                        message=str(self.message[index]),
                        actuator_names=self.topology.actuators,
                        tube_names=self.topology.tube_names, t_max_s=self.t_max_s,
                        stats={"n_steps": int(self.n_steps[index]),
                               "n_rejected": int(self.n_rejected[index])})

    def summary(self, threshold=None) -> Summary:
        """:func:`summarize` over the batch: arrays of shape (n_sys, n_act)."""
        return summarize(self.T, self.K, threshold)


def curve_arrays(curves, n_sys: int, n_act: int) -> dict:
    """The CurveSet's raw Hermite data as C-contiguous arrays for the kernel.

    Parameters
    ----------
    curves : CurveSet
        Shape (n_sys, n_act), or (n_act,) shared by every system.

    Returns
    -------
    dict
        ``Pv, Ps, Kv, Ks`` (n_sys, n_act, n_grid); ``g0, gh, dv_max`` (n_sys, n_act) and
        ``nl`` (n_sys, n_act), the index of each curve's last valid node.
    """
    n_grid = np.shape(curves.P_values)[-1]
    full = (n_sys, n_act, n_grid)
    out = {}
    try:
        for key, name in (("Pv", "P_values"), ("Ps", "P_slopes"), ("Kv", "K_values"),
                          ("Ks", "K_slopes")):
            out[key] = np.ascontiguousarray(np.broadcast_to(
                np.asarray(getattr(curves, name), float), full))
        for key, name in (("g0", "grid_start"), ("gh", "grid_step"), ("dv_max", "dV_max")):
            value = np.asarray(getattr(curves, name), float)
            if value.ndim and value.shape[-1:] == (n_grid,) and value.shape != (n_act,):
                value = value[..., 0]  # per-point storage of a per-curve constant
            out[key] = np.ascontiguousarray(np.broadcast_to(value, (n_sys, n_act)))
    except ValueError as exc:
        raise NetworkInputError(f"curves do not match the batch (n_sys={n_sys}, n_act={n_act}): "
                         f"{exc}") from None
    if np.any(out["gh"] <= 0):
        raise NetworkInputError("curves `grid_step` must be positive.")
    out["nl"] = np.ascontiguousarray(np.clip(np.rint((out["dv_max"] - out["g0"]) / out["gh"]),
                                             1, n_grid - 1).astype(np.int64))
    return out


def simulate_batch(curves, topology: Topology, *, conductance=None, tube_length_m=None,
                   tube_radius_m=None, tube_law: str = "xi", schedule: PulseSchedule,
                   t_end: float = 1.0, n_out: int = 1001, T_out=None, rtol: float = 1e-5,
                   atol: float = 1e-8, range_tol: float = 0.0, max_steps: int = 200_000,
                   fluid: Fluid = AIR, t_max_s: float = T_MAX_S,
                   losses: MinorLosses = PAPER_MINOR_LOSSES,
                   coefficients=None) -> BatchResponse:
    """Integrate a batch of networks sharing one topology.

    Parameters
    ----------
    curves : CurveSet, shape (n_sys, n_act)
        Actuator laws from ``ActuatorInterpolator.curves(thickness_m)``; shape (n_act,)
        is shared by every system.
    topology : Topology
        The network (n_act actuators, n_tube tubes).
    conductance : array_like, shape (n_sys, n_tube), optional
        Normalised xi per tube, for ``tube_law="xi"``.
    tube_length_m, tube_radius_m : array_like, shape (n_sys, n_tube), optional
        Tube length and radius [m] for ``"poiseuille"`` and the minor-loss laws.
    tube_law : {"xi", "poiseuille", "minor-loss", "minor-loss-printed"}
    schedule : PulseSchedule
        n_sys systems (or 1, shared).
    t_end : float
        Horizon in normalised time [-].
    n_out : int
        Number of uniformly spaced output times in [0, t_end] (ignored with ``T_out``).
    T_out : array_like, shape (n_T,), optional
        Explicit increasing output times in [0, t_end], first 0, last t_end.
    rtol, atol : float
        Local error tolerances of the Rosenbrock steps (relative, absolute in dV).
    range_tol : float
        A state above dV_max + range_tol (or below the library's small negative tolerance,
        ``actuator_fe.interpolation.NEGATIVE_DV_TOLERANCE``) marks the system infeasible,
        as ``CurveSet.in_range`` does.
    max_steps : int
        Step limit per system.
    fluid, t_max_s, losses
        Fluid, response time t_max [s] and minor-loss coefficients for the tube laws.
    coefficients : (array_like, array_like), optional
        Precomputed ``(xi0, beta)`` of :func:`~network.tube_laws.tube_coefficients` per
        tube (mixed laws); overrides ``tube_law`` and the tube parameters.

    Returns
    -------
    BatchResponse
    """
    n_act, n_tube = topology.n_act, topology.n_tube
    if coefficients is not None:  # per-tube laws already reduced to (xi0, beta)
        xi0, beta = (np.asarray(c, float) for c in coefficients)
    else:
        xi0, beta = tube_coefficients(tube_law, conductance=conductance,
                                      length_m=tube_length_m, radius_m=tube_radius_m,
                                      fluid=fluid, t_max_s=t_max_s, losses=losses)
    curve_shape = np.shape(curves.dV_max)
    candidates = [schedule.n_sys, xi0.shape[0] if xi0.ndim == 2 else 1,
                  curve_shape[0] if len(curve_shape) == 2 else 1]
    n_sys = max(candidates)
    if any(c not in (1, n_sys) for c in candidates):
        raise NetworkInputError(f"batch sizes disagree: schedule {schedule.n_sys}, tubes "
                         f"{xi0.shape}, curves {curve_shape}.")
    try:
        xi0 = np.ascontiguousarray(np.broadcast_to(xi0, (n_sys, n_tube)), dtype=float)
        beta = np.ascontiguousarray(np.broadcast_to(beta, (n_sys, n_tube)), dtype=float)
    except ValueError:
        raise NetworkInputError(f"tube arrays must have shape (n_sys, n_tube) = ({n_sys}, {n_tube}), "
                         f"got {np.shape(xi0)}.") from None
    data = curve_arrays(curves, n_sys, n_act)
    schedule = schedule.broadcast(n_sys)
    T = output_times(t_end, n_out, T_out)
    n_T = T.size
    dV = np.empty((n_sys, n_T, n_act))
    P, K = np.empty_like(dV), np.empty_like(dV)
    Q = np.empty((n_sys, n_T, n_tube))
    P_in = np.empty((n_sys, n_T))
    status = np.zeros(n_sys, dtype=np.int64)
    T_stop = np.zeros(n_sys)
    n_steps = np.zeros(n_sys, dtype=np.int64)
    n_rej = np.zeros(n_sys, dtype=np.int64)
    integrate_batch(data["Pv"], data["Ps"], data["Kv"], data["Ks"], data["g0"], data["gh"],
                    data["nl"], -float(NEGATIVE_DV_TOLERANCE), data["dv_max"], np.ascontiguousarray(topology.tube_from, dtype=np.int64),
                    np.ascontiguousarray(topology.tube_to, dtype=np.int64), xi0, beta,
                    np.ascontiguousarray(schedule.levels), np.ascontiguousarray(schedule.switch_times),
                    T, float(rtol), float(atol), float(range_tol), int(max_steps),
                    dV, P, K, Q, P_in, status, T_stop, n_steps, n_rej)
    message = np.array([_MESSAGES[int(s)].format(T=T_stop[k]) for k, s in enumerate(status)])
    return BatchResponse(T=T, dV=dV, P=P, K=K, Q=Q, P_in=P_in, ok=status == STATUS_OK,
                         message=message, n_steps=n_steps, n_rejected=n_rej,
                         topology=topology, t_max_s=t_max_s)


_MESSAGES = {
    STATUS_OK: "ok",
    STATUS_RANGE: "left the library's dV range at T = {T:.6g}",
    STATUS_STEP: "step size underflow at T = {T:.6g}",
    STATUS_MAXSTEPS: "too many steps (stopped at T = {T:.6g})",
}
