"""Responses of networks over time and the summary the design stage needs.

All arrays are in the normalised variables of the ODE (T, dV, P, K, Q); the properties
and :func:`tube_report` convert to SI.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from actuator_fe.constants import G_PA, KAPPA_REF_PER_M, V0_M3

from .errors import NetworkInputError
from .fluid import AIR, T_MAX_S, Fluid, flow_scale_m3_s, inertia_parameter
from .tube_laws import LAMINAR_REYNOLDS_LIMIT, reynolds_number


@dataclass(frozen=True, kw_only=True)
class Summary:
    """Per-actuator summary of a curvature history.

    Attributes
    ----------
    K_max : ndarray, shape (..., n_act)
        Maximum normalised curvature, refined between grid points [-].
    T_at_max : ndarray, shape (..., n_act)
        Normalised time of that maximum [-].
    time_above : ndarray, shape (..., n_act) or None
        Total normalised time with K > threshold [-]; None without a threshold.
    """

    K_max: np.ndarray
    T_at_max: np.ndarray
    time_above: np.ndarray | None = None


def summarize(T, K, threshold=None) -> Summary:
    """Maximum, time of maximum and time above a threshold of curvature histories.

    The discrete maximum is refined by the parabola through it and its two neighbours
    (vertex kept within the neighbours' interval) where the maximum is smooth: the second
    divided difference there must be negative and agree within a factor of 3 with those
    centred on the neighbours. At a kink (the peak of the first actuator is often at the
    end of the input pulse, where dV/dT jumps) the parabola would overshoot, so the grid
    point is kept; so it is at either end of the grid. Times above the threshold use
    linearly interpolated crossing times. Non-finite samples (a system stopped early) are
    ignored.

    Parameters
    ----------
    T : ndarray, shape (n_T,)
        Normalised times, increasing [-].
    K : ndarray, shape (..., n_T, n_act)
        Normalised curvature [-].
    threshold : array_like, optional
        Curvature threshold broadcastable to ``K.shape[:-2] + (n_act,)`` (the design uses
        0.05 K*_i).

    Returns
    -------
    Summary
    """
    T = np.asarray(T, float)
    K = np.asarray(K, float)
    if T.ndim != 1 or K.ndim < 2 or K.shape[-2] != T.size or T.size < 2:
        raise NetworkInputError(f"`K` must have shape (..., n_T, n_act) with n_T = len(T) >= 2; "
                         f"got T {T.shape} and K {K.shape}.")
    Kf = np.where(np.isfinite(K), K, -np.inf)
    i = np.argmax(Kf, axis=-2)                           # (..., n_act)
    take = lambda idx: np.take_along_axis(Kf, idx[..., None, :], axis=-2)[..., 0, :]
    n = T.size
    im, ip = np.clip(i - 1, 0, n - 1), np.clip(i + 1, 0, n - 1)
    k0, k1, k2 = take(im), take(i), take(ip)
    t0, t1, t2 = T[im], T[i], T[ip]
    interior = (i > 0) & (i < n - 1) & np.isfinite(k0) & np.isfinite(k2)
    # Parabola through (t0,k0), (t1,k1), (t2,k2) on a possibly non-uniform grid.
    with np.errstate(divide="ignore", invalid="ignore"):
        d01 = (k1 - k0) / (t1 - t0)
        d12 = (k2 - k1) / (t2 - t1)
        a = (d12 - d01) / (t2 - t0)                      # curvature coefficient (<= 0)
        b = d01 - a * (t0 + t1)
        tv = -b / (2.0 * a)
        refine = interior & (a < 0) & np.isfinite(tv) & _smooth_peak(T, Kf, i, a)
        tv = np.clip(tv, t0, t2)
        kv = k1 + d01 * (tv - t1) + a * (tv - t0) * (tv - t1)
    T_at_max = np.where(refine, tv, t1)
    K_max = np.where(refine, np.maximum(kv, k1), k1)
    time_above = None if threshold is None else _time_above(T, K, threshold)
    return Summary(K_max=K_max, T_at_max=T_at_max, time_above=time_above)


def _smooth_peak(T, Kf, i, a):
    """Whether the second divided differences centred on i - 1 and i + 1 (where they
    exist) have the sign of ``a`` (half the one at i) and agree with it within 3x."""
    n = T.size
    ok = np.ones(i.shape, bool)
    for shift in (-1, 1):
        j = i + shift
        has = (j >= 1) & (j <= n - 2)
        jj = np.clip(j, 1, n - 2)
        take = lambda idx: np.take_along_axis(Kf, idx[..., None, :], axis=-2)[..., 0, :]
        km, kc, kp = take(jj - 1), take(jj), take(jj + 1)
        tm, tc, tp = T[jj - 1], T[jj], T[jj + 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            half_dd = ((kp - kc) / (tp - tc) - (kc - km) / (tc - tm)) / (tp - tm)
            ratio = half_dd / a
        good = np.isfinite(ratio) & (ratio >= 1.0 / 3.0) & (ratio <= 3.0)
        ok &= ~has | good
    return ok


def _time_above(T, K, threshold):
    thr = np.broadcast_to(np.asarray(threshold, float), K.shape[:-2] + K.shape[-1:])[..., None, :]
    d = np.where(np.isfinite(K), K - thr, -np.inf)       # (..., n_T, n_act)
    a, b = d[..., :-1, :], d[..., 1:, :]
    dt = np.diff(T)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where((a > 0) & (b > 0), 1.0,
               np.where((a > 0) & (b <= 0), a / (a - b),
               np.where((a <= 0) & (b > 0), b / (b - a), 0.0)))
    frac = np.where(np.isfinite(frac), frac, 0.0)
    return (frac * dt).sum(axis=-2)


@dataclass(frozen=True, kw_only=True)
class Response:
    """Time history of one network.

    Attributes
    ----------
    T : ndarray, shape (n_T,)
        Normalised time t / t_max [-].
    dV, P, K : ndarray, shape (n_T, n_act)
        Normalised volume change, pressure and curvature of every actuator [-].
    Q : ndarray, shape (n_T, n_tube)
        Normalised tube flow q t_max / v0, positive from the tube's first node [-].
    P_in : ndarray, shape (n_T,)
        Normalised input pressure [-].
    ok : bool
        False when the system left the library's range or the integration failed.
    message : str
        Solver status or the reason for failure.
    actuator_names, tube_names : tuple of str
    t_max_s : float
        Response time t_max [s].
    tube_volume : ndarray, shape (n_T, n_tube) or None
        Integrated normalised flow through every tube (reference path, on request).
    Q_state : bool
        True when Q is an integrated state (the inertial tube law of Eq. S13).
    stats : dict
        Solver counters (steps, function and Jacobian evaluations).
    """

    T: np.ndarray
    dV: np.ndarray
    P: np.ndarray
    K: np.ndarray
    Q: np.ndarray
    P_in: np.ndarray
    ok: bool = True
    message: str = ""
    actuator_names: tuple = ()
    tube_names: tuple = ()
    t_max_s: float = T_MAX_S
    tube_volume: np.ndarray | None = None
    Q_state: bool = False
    stats: dict = field(default_factory=dict)

    def __post_init__(self):
        n_T = np.shape(self.T)[0]
        for key in ("dV", "P", "K", "Q"):
            if np.ndim(getattr(self, key)) != 2 or np.shape(getattr(self, key))[0] != n_T:
                raise NetworkInputError(f"Response `{key}` must have shape (n_T, n), n_T = {n_T}.")

    @property
    def t_s(self):
        """Time t [s], shape (n_T,)."""
        return self.T * self.t_max_s

    @property
    def kappa_per_m(self):
        """Curvature kappa [1/m], shape (n_T, n_act)."""
        return self.K * KAPPA_REF_PER_M

    @property
    def p_Pa(self):
        """Actuator gauge pressure p [Pa], shape (n_T, n_act)."""
        return self.P * G_PA

    @property
    def p_in_Pa(self):
        """Input gauge pressure [Pa], shape (n_T,)."""
        return self.P_in * G_PA

    @property
    def dv_m3(self):
        """Actuator volume change dv [m^3], shape (n_T, n_act)."""
        return self.dV * V0_M3

    @property
    def q_m3_s(self):
        """Tube flow q [m^3/s], shape (n_T, n_tube)."""
        return self.Q * flow_scale_m3_s(self.t_max_s)

    def summary(self, threshold=None) -> Summary:
        """:func:`summarize` of this response's curvature."""
        return summarize(self.T, self.K, threshold)


def tube_report(response: Response, radius_m, xi, *, fluid: Fluid = AIR) -> dict:
    """Per-tube flow, Reynolds number and inertia figures of a response.

    Parameters
    ----------
    response : Response
    radius_m : array_like, shape (n_tube,)
        Tube radii [m]; NaN where unknown (tube law "xi" without a radius).
    xi : array_like, shape (n_tube,)
        Zero-flow conductance of every tube [-].
    fluid : Fluid

    Returns
    -------
    dict
        ``reynolds`` (n_T, n_tube) [-], ``max_flow_m3_s``, ``max_reynolds``, ``laminar``
        (max Re <= 2300; True where Re is unknown), ``time_above_laminar_limit_s``
        (sampled time with Re > 2300), ``eps`` and ``eps_xi`` (Eq. S13-S14), each shape
        (n_tube,).
    """
    radius = np.broadcast_to(np.asarray(radius_m, float), (response.Q.shape[1],))
    q = response.q_m3_s
    with np.errstate(invalid="ignore"):
        re = reynolds_number(q, radius[None, :], fluid)
    finite = np.where(np.isfinite(q), np.abs(q), 0.0)
    known = np.isfinite(re)  # an xi tube without a radius has no Reynolds number: NaN
    max_re = np.where(known.any(axis=0), np.where(known, re, -np.inf).max(axis=0, initial=-np.inf), np.nan)
    eps = inertia_parameter(radius, fluid, response.t_max_s)
    over = np.where(np.isfinite(re), re, 0.0) > LAMINAR_REYNOLDS_LIMIT
    dt = np.gradient(response.t_s)[:, None]            # sample weights [s]
    return {"reynolds": re, "max_flow_m3_s": finite.max(axis=0), "max_reynolds": max_re,
            "laminar": ~(max_re > LAMINAR_REYNOLDS_LIMIT),
            "time_above_laminar_limit_s": (over * dt).sum(axis=0), "eps": eps,
            "eps_xi": eps * np.asarray(xi, float)}
