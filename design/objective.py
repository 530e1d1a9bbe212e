"""The paper's objective Z = sum_i (d_i + w tau_i) (Eqs. 7-10, S54-S57; SPEC.md section 6).

Pure kernels, vectorised over a population of simulated systems. The response arrays
follow the network's batch layout: ``K`` has shape ``(n_sys, n_T, n_act)`` on a common
time grid ``T`` of shape ``(n_T,)``.

Accuracy between grid points
----------------------------
The maximum and its time are refined below the grid spacing:

- a smooth maximum by the vertex of the parabola through the grid maximum and its two
  neighbours (error O(h^3) in the value);
- a kink: the inflow of an actuator fed by the source jumps when the input pulse ends, so
  it peaks with a corner at T = T_input, which a parabola rounds off (an O(h |dK/dT|)
  error). When a known kink time (``kinks``, the pulse's end) lies within the grid
  maximum's bracket, the peak of such an actuator (``kink_mask``) is taken at the kink,
  with the value extrapolated quadratically from the side that bends less (three grid
  points), whenever that exceeds the grid maximum. Actuators further down have a continuous inflow there.

What no refinement can recover is a feature narrower than the grid: after the pulse, an
actuator behind a fast tube (large xi) turns round on a time scale of about 1/xi.
`design.evaluate` chooses the grid for that (see ``DEFAULT_N_OUT`` there).

Threshold time tau is integrated with the crossings located by linear interpolation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Weight of the time above threshold, w (Eq. 7).
TAU_WEIGHT = 0.25
#: Threshold curvature as a fraction of the target, K_thres = 0.05 K*_i (Eq. 7).
THRESHOLD_FRACTION = 0.05


@dataclass(frozen=True, kw_only=True)
class ObjectiveTerms:
    """The objective and its parts for a population.

    Attributes
    ----------
    Z : ndarray, shape (n_sys,)
        Objective, sum over actuators of d + w tau [1].
    d : ndarray, shape (n_sys, n_act)
        Distance in the (K, T) plane between target and achieved peak [1].
    tau : ndarray, shape (n_sys, n_act)
        Normalised time with K above 0.05 K* [1].
    dK, dT : ndarray, shape (n_sys, n_act)
        Target minus achieved peak curvature and peak time [1].
    K_max, T_at_max : ndarray, shape (n_sys, n_act)
        Achieved peak curvature and its (refined) time [1].
    """

    Z: np.ndarray
    d: np.ndarray
    tau: np.ndarray
    dK: np.ndarray
    dT: np.ndarray
    K_max: np.ndarray
    T_at_max: np.ndarray


def _parabola_vertex(x0, x1, x2, y0, y1, y2):
    """Vertex of the parabola through three points (non-uniform spacing allowed)."""
    a, b = x1 - x0, x1 - x2
    num = a * a * (y1 - y2) - b * b * (y1 - y0)
    den = a * (y1 - y2) - b * (y1 - y0)
    with np.errstate(divide="ignore", invalid="ignore"):
        xv = x1 - 0.5 * num / den
    flat = ~np.isfinite(xv) | (den == 0)
    xv = np.where(flat, x1, np.clip(xv, x0, x2))
    return xv, _lagrange(x0, x1, x2, y0, y1, y2, xv)


def _lagrange(x0, x1, x2, y0, y1, y2, x):
    """Quadratic through three points evaluated at x."""
    with np.errstate(divide="ignore", invalid="ignore"):
        l0 = (x - x1) * (x - x2) / ((x0 - x1) * (x0 - x2))
        l1 = (x - x0) * (x - x2) / ((x1 - x0) * (x1 - x2))
        l2 = (x - x0) * (x - x1) / ((x2 - x0) * (x2 - x1))
    return l0 * y0 + l1 * y1 + l2 * y2


def refine_peaks(T, K, kinks=None, kink_mask=None):
    """Peak value and time of each response, refined between grid points.

    Parameters
    ----------
    T : ndarray, shape (n_T,)
        Increasing normalised times [1].
    K : ndarray, shape (n_sys, n_T, n_act)
        Normalised curvatures [1]. Non-finite values are ignored.
    kinks : ndarray, shape (n_sys,), optional
        A time per system where the responses may have a corner (the end of the input
        pulse, T_input) [1].
    kink_mask : ndarray of bool, shape (n_act,), optional
        Which actuators can have that corner: those fed directly by the source (their
        inflow jumps with the input). Default: all.

    Returns
    -------
    K_max, T_at_max : ndarray, shape (n_sys, n_act)
    """
    T = np.asarray(T, dtype=float)
    K = np.asarray(K, dtype=float)
    if K.ndim != 3 or K.shape[1] != T.size:
        raise ValueError(f"K must have shape (n_sys, n_T={T.size}, n_act), got {K.shape}")
    with np.errstate(invalid="ignore", divide="ignore"):
        return _refine_peaks(T, K, kinks, kink_mask)


def _refine_peaks(T, K, kinks, kink_mask):
    n_T = T.size
    Kf = np.where(np.isfinite(K), K, -np.inf)
    i = np.argmax(Kf, axis=1)                                   # (n_sys, n_act)
    k_grid = np.take_along_axis(Kf, i[:, None, :], axis=1)[:, 0, :]
    t_grid = T[i]
    k_best, t_best = k_grid.copy(), t_grid.copy()

    def at(idx):
        idx = np.clip(idx, 0, n_T - 1)
        return T[idx], np.take_along_axis(Kf, idx[:, None, :], axis=1)[:, 0, :]

    interior = (i > 0) & (i < n_T - 1)
    (x0, y0), (x1, y1), (x2, y2) = at(i - 1), at(i), at(i + 1)
    finite3 = np.isfinite(y0) & np.isfinite(y2)
    smooth = interior & finite3
    if kinks is not None:
        tk = np.broadcast_to(np.asarray(kinks, dtype=float).reshape(-1, 1), i.shape)
        near = (tk > x0) & (tk < x2) & interior
        if kink_mask is not None:
            near &= np.asarray(kink_mask, bool)[None, :]
        smooth &= ~near
        # One-sided quadratic extrapolation to the kink from the three grid points at or
        # before it and the three after it.
        j = np.searchsorted(T, tk, side="right") - 1              # T[j] <= tk < T[j+1]
        ok = near & (j >= 2) & (j + 3 <= n_T - 1)
        (a0, b0), (a1, b1), (a2, b2) = at(j - 2), at(j - 1), at(j)
        (c0, e0), (c1, e1), (c2, e2) = at(j + 1), at(j + 2), at(j + 3)
        left = _lagrange(a0, a1, a2, b0, b1, b2, tk)
        right = _lagrange(c0, c1, c2, e0, e1, e2, tk)
        # Trust the side that bends less (after the pulse the decay behind a fast tube
        # is sharp, and extrapolating it back overshoots).
        bend_left = np.abs(b0 - 2 * b1 + b2)
        bend_right = np.abs(e0 - 2 * e1 + e2)
        k_kink = np.where(bend_left <= bend_right, left, right)
        take = ok & np.isfinite(k_kink) & (k_kink > k_grid)
        k_best = np.where(take, k_kink, k_best)
        t_best = np.where(take, tk, t_best)
    xv, yv = _parabola_vertex(x0, x1, x2, y0, y1, y2)
    use = smooth & np.isfinite(yv) & (yv >= k_grid)
    k_best = np.where(np.isfinite(k_best), k_best, np.nan)  # an all-NaN response
    k_best = np.where(use, yv, k_best)
    t_best = np.where(use, xv, t_best)
    return k_best, t_best


def time_above(T, K, threshold):
    """Total time each response spends above a threshold (linear interpolation).

    Parameters
    ----------
    T : ndarray, shape (n_T,)
        Increasing normalised times [1].
    K : ndarray, shape (n_sys, n_T, n_act)
        Normalised curvatures [1]; non-finite values count as below the threshold.
    threshold : ndarray, broadcastable to (n_sys, n_act)
        Threshold curvature [1].

    Returns
    -------
    ndarray, shape (n_sys, n_act)
        Time with K > threshold, within [T[0], T[-1]] [1].
    """
    T = np.asarray(T, dtype=float)
    K = np.asarray(K, dtype=float)
    thr = np.asarray(threshold, dtype=float)
    thr = np.broadcast_to(thr, (K.shape[0], K.shape[2]))[:, None, :]
    g = np.where(np.isfinite(K), K - thr, -1.0)
    a, b = g[:, :-1, :], g[:, 1:, :]                             # ends of each interval
    h = np.diff(T)[None, :, None]
    pa, pb = a > 0, b > 0
    frac = (pa & pb).astype(float)
    cross = pa != pb  # one end above: the part above is the positive end over |a - b|
    frac[cross] = np.maximum(a[cross], b[cross]) / np.abs(a[cross] - b[cross])
    return np.sum(h * frac, axis=1)


def objective(T, K, K_target, T_target, *, weight=TAU_WEIGHT, kinks=None,
              kink_mask=None) -> ObjectiveTerms:
    """The paper's objective for a population of responses.

    Parameters
    ----------
    T : ndarray, shape (n_T,)
        Normalised times, covering the horizon [0, 1] [1].
    K : ndarray, shape (n_sys, n_T, n_act)
        Normalised curvature responses [1].
    K_target, T_target : ndarray, shape (n_act,) or (n_sys, n_act)
        Target peak curvatures K*_i and their times T*_i [1].
    weight : float
        w, the weight of the time above threshold.
    kinks : ndarray, shape (n_sys,), optional
        Known corner time of each system's responses (the pulse end T_input) [1].
    kink_mask : ndarray of bool, shape (n_act,), optional
        The actuators fed directly by the source, the only ones with that corner.

    Returns
    -------
    ObjectiveTerms
    """
    K = np.asarray(K, dtype=float)
    n_sys, _, n_act = K.shape
    Kt = np.broadcast_to(np.asarray(K_target, dtype=float), (n_sys, n_act))
    Tt = np.broadcast_to(np.asarray(T_target, dtype=float), (n_sys, n_act))
    k_max, t_max = refine_peaks(T, K, kinks, kink_mask)
    dK = Kt - k_max
    dT = Tt - t_max
    d = np.hypot(dK, dT)
    tau = time_above(T, K, THRESHOLD_FRACTION * Kt)
    Z = np.sum(d + weight * tau, axis=1)
    return ObjectiveTerms(Z=Z, d=d, tau=tau, dK=dK, dT=dT, K_max=k_max, T_at_max=t_max)
