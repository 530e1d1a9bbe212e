"""Compiled kernel of the batched network integrator (numba; pure Python without it).

One L-stable Rosenbrock method of order 2(3) (Shampine & Reichelt's ode23s scheme: one
Jacobian and one LU per step, three function evaluations, continuous extension of order
2) with adaptive steps, integrated system by system and piece by piece of the input
schedule, so that every input jump is a step boundary. The right-hand side is Eq. S17 on
a graph::

    dV_j/dT = sum_e incidence[j, e] Q_e,
    Q_e = 2 xi0_e dP_e / (1 + sqrt(1 + 4 beta_e xi0_e |dP_e|)),  dP_e = P_from - P_to,

with P_j = P(dV_j) the actuator's cubic-Hermite pressure law on a regular dV grid (the
library's raw data), extended linearly beyond the grid so that a small undershoot below
dV = 0 stays well posed. The analytic Jacobian is exact.

Everything here is arrays in, arrays out; no I/O.
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba is optional: without it the same code runs (slowly) as Python
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def njit(*args, **kwargs):
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

#: Status codes per system.
STATUS_OK, STATUS_RANGE, STATUS_STEP, STATUS_MAXSTEPS = 0, 1, 2, 3

#: From this many actuators on, W is factored on its sparsity pattern (`_lu_pattern`);
#: below, the dense loops are faster. 50 systems, best of 7, the two kernels alternated
#: three times (twentieth session): 4 actuators 0.0586-0.0590 s on the pattern against
#: 0.0531-0.0570 s dense, 40 in 4 chains 0.277-0.283 s against 0.364-0.378 s; single
#: runs: 10 actuators 0.095 against 0.090 s, 20 in 4 chains 0.132 against 0.141 s.
#: Both give the same bits.
PATTERN_FROM_ACTUATORS = 16

_D = 1.0 / (2.0 + math.sqrt(2.0))
_E32 = 6.0 + math.sqrt(2.0)


@njit(cache=True)
def hermite(values, slopes, start, step, last, x):
    """Cubic Hermite value and slope at x of a law sampled on a regular grid.

    Parameters
    ----------
    values, slopes : ndarray, shape (n_grid,)
        Law and its derivative at ``start + k step`` (NaN beyond ``last``).
    start, step : float
        Grid origin and spacing.
    last : int
        Index of the last valid node (>= 1).
    x : float
        Abscissa; linear extension with the end slope outside [start, start + last step]
        (below 0 this is the library's own continuation).

    Returns
    -------
    (float, float)
        Value and derivative.
    """
    u = (x - start) / step
    if u <= 0.0:
        return values[0] + slopes[0] * (x - start), slopes[0]
    if u >= last:
        return values[last] + slopes[last] * (x - start - last * step), slopes[last]
    k = int(u)
    if k > last - 1:
        k = last - 1
    t = u - k
    y0, y1 = values[k], values[k + 1]
    m0, m1 = slopes[k] * step, slopes[k + 1] * step
    t2 = t * t
    t3 = t2 * t
    val = ((2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * m0
           + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * m1)
    der = ((6 * t2 - 6 * t) * y0 + (3 * t2 - 4 * t + 1) * m0
           + (-6 * t2 + 6 * t) * y1 + (3 * t2 - 2 * t) * m1) / step
    return val, der


@njit(cache=True)
def _rhs(y, p_in, s, Pv, Ps, g0, gh, nl, tfrom, tto, xi0, beta, f, J, P, dP, Q, want_jac):
    """f = dV/dT (and J = df/dV if want_jac) of system s; fills P, dP (slopes) and Q."""
    n_act = y.shape[0]
    for j in range(n_act):
        P[j], dP[j] = hermite(Pv[s, j], Ps[s, j], g0[s, j], gh[s, j], nl[s, j], y[j])
        f[j] = 0.0
        if want_jac:
            for k in range(n_act):
                J[j, k] = 0.0
    for e in range(tfrom.shape[0]):
        a, b = tfrom[e], tto[e]
        pa = p_in if a < 0 else P[a]
        pb = p_in if b < 0 else P[b]
        drop = pa - pb
        root = math.sqrt(1.0 + 4.0 * beta[s, e] * xi0[s, e] * abs(drop))
        q = 2.0 * xi0[s, e] * drop / (1.0 + root)
        Q[e] = q
        if b >= 0:
            f[b] += q
        if a >= 0:
            f[a] -= q
        if want_jac:
            g = xi0[s, e] / root
            if a >= 0:
                if b >= 0:
                    J[b, a] += g * dP[a]
                J[a, a] -= g * dP[a]
            if b >= 0:
                J[b, b] -= g * dP[b]
                if a >= 0:
                    J[a, b] += g * dP[b]


@njit(cache=True)
def _lu(A, piv):
    """In-place LU with partial pivoting of a small dense matrix; False if singular.

    Rows whose multiplier is zero are skipped, which changes no bit of the result (each
    skipped update subtracts 0 * a finite entry) and keeps a sparse matrix cheap:
    W = I - h d J of a network is column diagonally dominant (each actuator's outflows
    reach its neighbours or the source), so partial pivoting never swaps rows. Chains,
    and parallel chains from the source, then factor without fill, in O(n^2) tests
    instead of O(n^3) products; an actuator feeding several others fills the rows of
    those among themselves.
    """
    n = A.shape[0]
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        piv[k] = p
        if big == 0.0:
            return False
        if p != k:
            for c in range(n):
                tmp = A[k, c]
                A[k, c] = A[p, c]
                A[p, c] = tmp
        for i in range(k + 1, n):
            if A[i, k] == 0.0:
                continue
            A[i, k] /= A[k, k]
            for c in range(k + 1, n):
                A[i, c] -= A[i, k] * A[k, c]
    return True


@njit(cache=True)
def _solve(A, piv, b):
    """Solve in place with the factors of :func:`_lu` (zero factors skipped, as there)."""
    n = A.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
        if b[k] == 0.0:
            continue
        for i in range(k + 1, n):
            b[i] -= A[i, k] * b[k]
    for k in range(n - 1, -1, -1):
        for c in range(k + 1, n):
            if A[k, c] != 0.0:
                b[k] -= A[k, c] * b[c]
        b[k] /= A[k, k]


@njit(cache=True)
def _pattern(n_act, tfrom, tto):
    """Where the LU factors of W = I - h d J can be nonzero when no rows are swapped.

    Returns
    -------
    low_ptr, low_idx : ndarray of int64
        Rows i > k of column k's multipliers: ``low_idx[low_ptr[k]:low_ptr[k + 1]]``,
        ascending.
    up_ptr, up_idx : ndarray of int64
        Columns c > k of row k of U, the same way.
    """
    S = np.zeros((n_act, n_act), dtype=np.bool_)
    for j in range(n_act):
        S[j, j] = True
    for e in range(tfrom.shape[0]):
        if tfrom[e] >= 0 and tto[e] >= 0:
            S[tfrom[e], tto[e]] = True
            S[tto[e], tfrom[e]] = True
    for k in range(n_act):  # symbolic elimination: the fill
        for i in range(k + 1, n_act):
            if S[i, k]:
                for c in range(k + 1, n_act):
                    if S[k, c]:
                        S[i, c] = True
    low_ptr = np.zeros(n_act + 1, dtype=np.int64)
    up_ptr = np.zeros(n_act + 1, dtype=np.int64)
    for k in range(n_act):
        nl_, nu_ = 0, 0
        for i in range(k + 1, n_act):
            if S[i, k]:
                nl_ += 1
            if S[k, i]:
                nu_ += 1
        low_ptr[k + 1] = low_ptr[k] + nl_
        up_ptr[k + 1] = up_ptr[k] + nu_
    low_idx = np.empty(low_ptr[n_act], dtype=np.int64)
    up_idx = np.empty(up_ptr[n_act], dtype=np.int64)
    for k in range(n_act):
        a, b = low_ptr[k], up_ptr[k]
        for i in range(k + 1, n_act):
            if S[i, k]:
                low_idx[a] = i
                a += 1
            if S[k, i]:
                up_idx[b] = i
                b += 1
    return low_ptr, low_idx, up_ptr, up_idx


@njit(cache=True)
def _lu_pattern(A, h_d, J, low_ptr, low_idx, up_ptr, up_idx):
    """W = I - h_d J on the pattern of `_pattern`, factored there as `_lu` would.

    Returns 1 (factored), 0 (singular, as `_lu`'s False) or 2 (a row swap is needed:
    the caller then builds the whole W and uses `_lu`). Entries outside the pattern are
    neither written nor read; in `_lu` they hold zeros whose products change no bit, so
    the factors on the pattern are the same bits as `_lu`'s.
    """
    n = A.shape[0]
    for k in range(n):
        A[k, k] = -h_d * J[k, k]
        A[k, k] += 1.0
        for q in range(low_ptr[k], low_ptr[k + 1]):
            A[low_idx[q], k] = -h_d * J[low_idx[q], k]
        for q in range(up_ptr[k], up_ptr[k + 1]):
            A[k, up_idx[q]] = -h_d * J[k, up_idx[q]]
    for k in range(n):
        big = abs(A[k, k])
        for q in range(low_ptr[k], low_ptr[k + 1]):
            if abs(A[low_idx[q], k]) > big:
                return 2
        if big == 0.0:
            return 0
        for q in range(low_ptr[k], low_ptr[k + 1]):
            i = low_idx[q]
            if A[i, k] == 0.0:
                continue
            A[i, k] /= A[k, k]
            for r in range(up_ptr[k], up_ptr[k + 1]):
                c = up_idx[r]
                A[i, c] -= A[i, k] * A[k, c]
    return 1


@njit(cache=True)
def _solve_pattern(A, b, low_ptr, low_idx, up_ptr, up_idx):
    """Solve in place with the factors of `_lu_pattern` (`_solve`'s arithmetic)."""
    n = A.shape[0]
    for k in range(n):
        if b[k] == 0.0:
            continue
        for q in range(low_ptr[k], low_ptr[k + 1]):
            b[low_idx[q]] -= A[low_idx[q], k] * b[k]
    for k in range(n - 1, -1, -1):
        for q in range(up_ptr[k], up_ptr[k + 1]):
            c = up_idx[q]
            if A[k, c] != 0.0:
                b[k] -= A[k, c] * b[c]
        b[k] /= A[k, k]


@njit(cache=True)
def _emit(s, io, y, p_in, Pv, Ps, Kv, Ks, g0, gh, nl, tfrom, tto, xi0, beta,
          dV_out, P_out, K_out, Q_out, Pin_out, f, J, P, dP, Q):
    _rhs(y, p_in, s, Pv, Ps, g0, gh, nl, tfrom, tto, xi0, beta, f, J, P, dP, Q, False)
    for j in range(y.shape[0]):
        dV_out[s, io, j] = y[j]
        P_out[s, io, j] = P[j]
        K_out[s, io, j] = hermite(Kv[s, j], Ks[s, j], g0[s, j], gh[s, j], nl[s, j], y[j])[0]
    for e in range(Q.shape[0]):
        Q_out[s, io, e] = Q[e]
    Pin_out[s, io] = p_in


@njit(cache=True)
def integrate_batch(Pv, Ps, Kv, Ks, g0, gh, nl, dv_min, dv_max, tfrom, tto, xi0, beta,
                    levels, switch, T_out, rtol, atol, range_tol, max_steps,
                    dV_out, P_out, K_out, Q_out, Pin_out, status, T_stop, n_steps, n_reject):
    """Integrate every system of the batch; results written into the output arrays.

    Parameters
    ----------
    Pv, Ps, Kv, Ks : ndarray, shape (n_sys, n_act, n_grid)
        Pressure and curvature values and slopes on the regular dV grid [-].
    g0, gh : ndarray, shape (n_sys, n_act)
        Grid origin and spacing [-].
    nl : ndarray of int64, shape (n_sys, n_act)
        Index of each curve's last valid grid node.
    dv_min : float
        Lower end of the valid dV range (the library's small negative tolerance) [-].
    dv_max : ndarray, shape (n_sys, n_act)
        Upper end of each actuator's valid dV range [-].
    tfrom, tto : ndarray of int64, shape (n_tube,)
        Actuator index of each tube's ends, -1 for the source.
    xi0, beta : ndarray, shape (n_sys, n_tube)
        Tube-law coefficients.
    levels, switch : ndarray, shape (n_sys, n_pieces)
        Input schedule (normalised pressure, start time of each piece).
    T_out : ndarray, shape (n_T,)
        Output times, increasing, in [0, T_out[-1]]; T_out[-1] is the horizon.
    rtol, atol : float
        Local error tolerances.
    range_tol : float
        A state below dv_min or above dv_max + range_tol stops the system.
    max_steps : int
        Per-system step limit.
    dV_out, P_out, K_out : ndarray, shape (n_sys, n_T, n_act)
    Q_out : ndarray, shape (n_sys, n_T, n_tube)
    Pin_out : ndarray, shape (n_sys, n_T)
        Filled with results (NaN after a stop).
    status : ndarray of int64, shape (n_sys,)
    T_stop, n_steps, n_reject : ndarray, shape (n_sys,)
    """
    n_sys, n_act = g0.shape
    n_tube = tfrom.shape[0]
    n_T = T_out.shape[0]
    t_end = T_out[n_T - 1]
    y = np.empty(n_act)
    ynew = np.empty(n_act)
    ytmp = np.empty(n_act)
    f0 = np.empty(n_act)
    f1 = np.empty(n_act)
    f2 = np.empty(n_act)
    k1 = np.empty(n_act)
    k2 = np.empty(n_act)
    k3 = np.empty(n_act)
    J = np.empty((n_act, n_act))
    W = np.empty((n_act, n_act))
    low_ptr, low_idx, up_ptr, up_idx = _pattern(n_act, tfrom, tto)
    small = n_act < PATTERN_FROM_ACTUATORS
    piv = np.empty(n_act, dtype=np.int64)
    P = np.empty(n_act)
    dP = np.empty(n_act)
    Q = np.empty(n_tube)
    n_pieces = levels.shape[1]
    for s in range(n_sys):
        for j in range(n_act):
            y[j] = 0.0
        io = 0
        steps = 0
        rejects = 0
        stat = STATUS_OK
        t = 0.0
        h = -1.0
        for piece in range(n_pieces):
            a = switch[s, piece]
            b = switch[s, piece + 1] if piece + 1 < n_pieces else t_end
            if b > t_end:
                b = t_end
            last = b >= t_end
            if b <= a or a >= t_end:
                continue
            p_in = levels[s, piece]
            t = a
            while io < n_T and T_out[io] <= t:
                _emit(s, io, y, p_in, Pv, Ps, Kv, Ks, g0, gh, nl, tfrom, tto, xi0, beta,
                      dV_out, P_out, K_out, Q_out, Pin_out, f0, J, P, dP, Q)
                io += 1
            _rhs(y, p_in, s, Pv, Ps, g0, gh, nl, tfrom, tto, xi0, beta, f0, J, P, dP, Q, True)
            # Initial step from the scaled derivative (Hairer-Wanner II.4), every piece:
            # an input jump resets the fast time scale.
            d0 = 0.0
            d1 = 0.0
            for j in range(n_act):
                sc = atol + rtol * abs(y[j])
                d0 = max(d0, abs(y[j]) / sc)
                d1 = max(d1, abs(f0[j]) / sc)
            h = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
            h = min(h, b - a)
            while t < b:
                if steps >= max_steps:
                    stat = STATUS_MAXSTEPS
                    break
                if b - t <= h * 1.01:
                    h = b - t
                if h < 1e-14 * max(1.0, abs(t)):
                    stat = STATUS_STEP
                    break
                code = 2 if small else _lu_pattern(W, h * _D, J, low_ptr, low_idx, up_ptr, up_idx)
                dense = code == 2
                if dense:  # small, or a row swap: the whole matrix, partial pivoting
                    for i in range(n_act):
                        for c in range(n_act):
                            W[i, c] = -h * _D * J[i, c]
                        W[i, i] += 1.0
                    code = 1 if _lu(W, piv) else 0
                if code == 0:
                    h *= 0.5
                    continue
                for j in range(n_act):
                    k1[j] = f0[j]
                # the three solves branch here, not in a helper: one cost 4-50 % more on
                # 50 systems of 4 actuators (0.0558-0.0806 s against 0.0531-0.0540 s)
                if dense:
                    _solve(W, piv, k1)
                else:
                    _solve_pattern(W, k1, low_ptr, low_idx, up_ptr, up_idx)
                for j in range(n_act):
                    ytmp[j] = y[j] + 0.5 * h * k1[j]
                _rhs(ytmp, p_in, s, Pv, Ps, g0, gh, nl, tfrom, tto, xi0, beta, f1, J, P, dP, Q, False)
                for j in range(n_act):
                    k2[j] = f1[j] - k1[j]
                if dense:
                    _solve(W, piv, k2)
                else:
                    _solve_pattern(W, k2, low_ptr, low_idx, up_ptr, up_idx)
                for j in range(n_act):
                    k2[j] += k1[j]
                    ynew[j] = y[j] + h * k2[j]
                _rhs(ynew, p_in, s, Pv, Ps, g0, gh, nl, tfrom, tto, xi0, beta, f2, J, P, dP, Q, False)
                for j in range(n_act):
                    k3[j] = f2[j] - _E32 * (k2[j] - f1[j]) - 2.0 * (k1[j] - f0[j])
                if dense:
                    _solve(W, piv, k3)
                else:
                    _solve_pattern(W, k3, low_ptr, low_idx, up_ptr, up_idx)
                err = 0.0
                for j in range(n_act):
                    sc = atol + rtol * max(abs(y[j]), abs(ynew[j]))
                    e = h / 6.0 * abs(k1[j] - 2.0 * k2[j] + k3[j]) / sc
                    if e > err:
                        err = e
                # On rejection y, f0 and J are unchanged (the stages only use scratch).
                if not math.isfinite(err):
                    rejects += 1
                    h *= 0.1
                    continue
                if err > 1.0:
                    rejects += 1
                    h *= max(0.1, 0.8 * err ** (-1.0 / 3.0))
                    continue
                steps += 1
                t_new = b if b - t <= h else t + h
                # Dense output (order 2) for the output times inside (t, t_new].
                while io < n_T and (T_out[io] < t_new or (last and T_out[io] <= t_new)):
                    th = (T_out[io] - t) / h
                    for j in range(n_act):
                        ytmp[j] = y[j] + h * (th * (1.0 - th) / (1.0 - 2.0 * _D) * k1[j]
                                              + th * (th - 2.0 * _D) / (1.0 - 2.0 * _D) * k2[j])
                    _emit(s, io, ytmp, p_in, Pv, Ps, Kv, Ks, g0, gh, nl, tfrom, tto, xi0, beta,
                          dV_out, P_out, K_out, Q_out, Pin_out, f1, W, P, dP, Q)
                    io += 1
                t = t_new
                for j in range(n_act):
                    y[j] = ynew[j]
                for j in range(n_act):
                    if y[j] < dv_min or y[j] > dv_max[s, j] + range_tol:
                        stat = STATUS_RANGE
                if stat != STATUS_OK:
                    break
                h *= min(5.0, max(0.2, 0.8 * max(err, 1e-12) ** (-1.0 / 3.0)))
                # f at the new point (FSAL) with its Jacobian for the next step
                _rhs(y, p_in, s, Pv, Ps, g0, gh, nl, tfrom, tto, xi0, beta, f0, J, P, dP, Q, True)
            if stat != STATUS_OK:
                break
        status[s] = stat
        T_stop[s] = t
        n_steps[s] = steps
        n_reject[s] = rejects
        while io < n_T:
            for j in range(n_act):
                dV_out[s, io, j] = np.nan
                P_out[s, io, j] = np.nan
                K_out[s, io, j] = np.nan
            for e in range(n_tube):
                Q_out[s, io, e] = np.nan
            Pin_out[s, io] = np.nan
            io += 1
