"""Interpolation of the actuator library: P(dV; t) and K(dV; t).

Linear in thickness t, shape-preserving (monotone piecewise cubic Hermite, Fritsch-
Carlson slopes) in the normalised volume change dV on the library's regular grid.
Pure numpy: no file access here (see `actuator_fe.library`).

Valid range. Each thickness row of the grid is valid up to its own ``dV_max`` (the last
grid node not beyond the last converged FE point); between two rows the valid range is
the smaller of the two, so a query never blends a row with missing data. Below zero the
curves are continued linearly with their slope at dV = 0 (the small-strain response)
down to ``-NEGATIVE_DV_TOLERANCE``, so an integrator may undershoot zero slightly while
an actuator deflates. Anything else outside the range raises `LibraryRangeError`
(``strict=True``) or is clamped to the range (``strict=False``, for integrators, which
must then check `CurveSet.in_range` and mark the system infeasible).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: How far below dV = 0 the curves continue linearly [1] (0.1 % of v0).
NEGATIVE_DV_TOLERANCE = 1e-3


class LibraryRangeError(ValueError):
    """A query lies outside the library's thickness or volume range."""


def curve_at(x, y, points) -> np.ndarray:
    """A raw curve y(x) (x increasing) interpolated shape-preservingly (scipy's PCHIP)
    at ``points``, up to its last point (1e-12 relative slack); NaN beyond it."""
    from scipy.interpolate import PchipInterpolator

    x, points = np.asarray(x, dtype=float), np.asarray(points, dtype=float)
    out = np.full(points.shape, np.nan)
    inside = points <= x[-1] * (1 + 1e-12)
    out[inside] = PchipInterpolator(x, y)(points[inside])
    return out


def pchip_slopes(x_step: float, y: np.ndarray) -> np.ndarray:
    """Fritsch-Carlson (PCHIP) node slopes for data on a regular grid.

    Parameters
    ----------
    x_step : float
        Grid spacing.
    y : ndarray, shape (..., n)
        Values at the nodes. Each row is used up to its first NaN (the end of its valid
        range); slopes there and beyond are NaN.

    Returns
    -------
    ndarray, shape (..., n)
        Slopes dy/dx that keep the Hermite interpolant monotone wherever the data are.
    """
    y = np.asarray(y, dtype=float)
    out = np.full_like(y, np.nan)
    for idx in np.ndindex(y.shape[:-1]):
        row = y[idx]
        finite = np.isfinite(row)
        n = row.size if finite.all() else int(np.argmin(finite))
        if n >= 2:
            out[idx][:n] = _pchip_row(x_step, row[:n])
    return out


def _pchip_row(h: float, y: np.ndarray) -> np.ndarray:
    delta = np.diff(y) / h
    d = np.zeros_like(y)
    if y.size == 2:
        d[:] = delta[0]
        return d
    dl, dr = delta[:-1], delta[1:]
    same = dl * dr > 0
    d[1:-1] = np.where(same, 2.0 / (1.0 / np.where(same, dl, 1.0) + 1.0 / np.where(same, dr, 1.0)), 0.0)
    for end, d0, d1 in ((0, delta[0], delta[1]), (-1, delta[-1], delta[-2])):
        e = (3.0 * d0 - d1) / 2.0  # three-point one-sided estimate, limited as in PCHIP
        if np.sign(e) != np.sign(d0):
            e = 0.0
        elif np.sign(d0) != np.sign(d1) and abs(e) > 3 * abs(d0):
            e = 3 * d0
        d[end] = e
    return d


def _hermite(values, slopes, start, step, dV, last):
    """Evaluate cubic Hermite data; values/slopes (M, n), dV (B, M), last (M,) the index
    of each row's last valid node. Returns f, df."""
    u = (dV - start) / step
    j = np.clip(np.floor(u).astype(np.intp), 0, last[None, :] - 1)
    s = u - j
    m = np.arange(values.shape[0])[None, :]
    y0, y1 = values[m, j], values[m, j + 1]
    d0, d1 = slopes[m, j] * step, slopes[m, j + 1] * step
    s2, s3 = s * s, s * s * s
    f = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * d0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * d1
    df = ((6 * s2 - 6 * s) * (y0 - y1) + (3 * s2 - 4 * s + 1) * d0 + (3 * s2 - 2 * s) * d1) / step
    return f, df


@dataclass(frozen=True, kw_only=True)
class CurveSet:
    """The P(dV) and K(dV) curves of a set of actuators with given thicknesses.

    The Hermite data are the library rows blended linearly in thickness, so evaluating
    them is exactly the library's interpolant. Shapes: ``S`` is the shape of the
    thickness array the set was made for; a query ``dV`` has shape ``(..., *S)``.

    Attributes
    ----------
    thickness_m : ndarray, shape S
    grid_start, grid_step : float
        The regular dV grid: node k is at ``grid_start + k * grid_step``.
    P_values, P_slopes, K_values, K_slopes : ndarray, shape S + (n_grid,)
        Cubic Hermite data (values and d/d dV at the nodes); NaN beyond ``dV_max``.
    dV_max : ndarray, shape S
        Upper end of each actuator's valid range [1].
    """

    thickness_m: np.ndarray
    grid_start: float
    grid_step: float
    P_values: np.ndarray
    P_slopes: np.ndarray
    K_values: np.ndarray
    K_slopes: np.ndarray
    dV_max: np.ndarray

    @property
    def shape(self) -> tuple[int, ...]:
        return self.thickness_m.shape

    def in_range(self, dV) -> np.ndarray:
        """Boolean mask, shape of broadcast dV: inside [-tolerance, dV_max]."""
        dV = np.asarray(dV, dtype=float)
        return (dV >= -NEGATIVE_DV_TOLERANCE) & (dV <= self.dV_max)

    def _eval(self, which: str, dV, strict: bool):
        dV = np.asarray(dV, dtype=float)
        full = np.broadcast_to(dV, np.broadcast_shapes(dV.shape, self.shape))
        if strict and not np.all(self.in_range(full)):
            bad = full[~self.in_range(full)]
            raise LibraryRangeError(
                f"dV = {bad.flat[0]:.6g} is outside the library's valid volume range "
                f"[{-NEGATIVE_DV_TOLERANCE:g}, dV_max] (dV_max here: "
                f"{np.min(self.dV_max):.6g} ... {np.max(self.dV_max):.6g})")
        M = int(np.prod(self.shape, dtype=int))
        flat = full.reshape(-1, M)
        hi = np.broadcast_to(self.dV_max.reshape(1, M), flat.shape)
        x = np.clip(flat, -NEGATIVE_DV_TOLERANCE, hi)
        values = getattr(self, f"{which}_values").reshape(M, -1)
        slopes = getattr(self, f"{which}_slopes").reshape(M, -1)
        last = np.rint((self.dV_max.reshape(M) - self.grid_start) / self.grid_step).astype(np.intp)
        f, df = _hermite(values, slopes, self.grid_start, self.grid_step, np.maximum(x, 0.0), last)
        neg = x < 0  # linear continuation below zero with the slope at zero
        if np.any(neg):
            s0 = np.broadcast_to(slopes[:, 0][None, :], x.shape)
            v0 = np.broadcast_to(values[:, 0][None, :], x.shape)
            f = np.where(neg, v0 + s0 * x, f)
            df = np.where(neg, s0, df)
        return f.reshape(full.shape), df.reshape(full.shape)

    def pressure(self, dV, *, strict: bool = True) -> np.ndarray:
        """Normalised cavity pressure P = p/G at normalised volume change dV."""
        return self._eval("P", dV, strict)[0]

    def pressure_slope(self, dV, *, strict: bool = True) -> np.ndarray:
        """dP/d(dV), for Jacobians."""
        return self._eval("P", dV, strict)[1]

    def curvature(self, dV, *, strict: bool = True) -> np.ndarray:
        """Normalised curvature K = kappa/kappa_ref at normalised volume change dV."""
        return self._eval("K", dV, strict)[0]


@dataclass(frozen=True, kw_only=True)
class ActuatorInterpolator:
    """P(dV; t), K(dV; t) over the library's (thickness x dV) grid.

    Attributes
    ----------
    thickness_m : ndarray, shape (n_t,)
        Library thicknesses, strictly increasing [m].
    dV : ndarray, shape (n_v,)
        Regular normalised-volume grid, starting at 0.
    P, K : ndarray, shape (n_t, n_v)
        Normalised pressure and curvature; NaN beyond each row's valid range.
    """

    thickness_m: np.ndarray
    dV: np.ndarray
    P: np.ndarray
    K: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.thickness_m, dtype=float)
        if t.ndim != 1 or t.size < 1 or np.any(np.diff(t) <= 0):
            raise ValueError("thickness_m must be a strictly increasing 1-D array")
        step = np.diff(self.dV)
        if self.dV[0] != 0.0 or not np.allclose(step, step[0], rtol=1e-9, atol=0):
            raise ValueError("dV grid must be regular and start at 0")
        object.__setattr__(self, "_step", float(step[0]))
        object.__setattr__(self, "_P_slopes", pchip_slopes(self._step, self.P))
        object.__setattr__(self, "_K_slopes", pchip_slopes(self._step, self.K))
        valid = np.isfinite(self.P) & np.isfinite(self.K)
        last = np.where(valid.all(axis=1), valid.shape[1] - 1, np.argmin(valid, axis=1) - 1)
        if np.any(last < 1):
            raise ValueError("every library row needs at least two valid dV nodes")
        object.__setattr__(self, "_row_dV_max", self.dV[last])

    @property
    def thickness_range_m(self) -> tuple[float, float]:
        return float(self.thickness_m[0]), float(self.thickness_m[-1])

    @property
    def row_dV_max(self) -> np.ndarray:
        """Valid dV range of each library thickness, shape (n_t,)."""
        return self._row_dV_max

    def dV_max(self, thickness_m) -> np.ndarray:
        """Upper end of the valid dV range at the given thicknesses."""
        return self.curves(thickness_m).dV_max

    def curves(self, thickness_m) -> CurveSet:
        """The curves for actuators of thickness ``thickness_m`` (any shape S) [m].

        Raises
        ------
        LibraryRangeError
            If a thickness lies outside the library's range.
        """
        t = np.asarray(thickness_m, dtype=float)
        lo, hi = self.thickness_range_m
        tol = 1e-12
        if not np.all((t >= lo - tol) & (t <= hi + tol)):
            bad = t[~((t >= lo - tol) & (t <= hi + tol))].flat[0]
            raise LibraryRangeError(
                f"thickness {bad * 1e3:.4g} mm is outside the library's range "
                f"[{lo * 1e3:.4g}, {hi * 1e3:.4g}] mm")
        n_t = self.thickness_m.size
        if n_t == 1:
            i = np.zeros(t.shape, dtype=np.intp)
            w = np.zeros(t.shape)
            i1 = i
        else:
            i = np.clip(np.searchsorted(self.thickness_m, t, side="right") - 1, 0, n_t - 2)
            i1 = i + 1
            w = np.clip((t - self.thickness_m[i]) / (self.thickness_m[i1] - self.thickness_m[i]), 0.0, 1.0)
        wv = w[..., None]

        def blend(a):
            # 0 * NaN stays NaN, but a zero-weight neighbour beyond its range must not
            # invalidate the row: take that row's own value where the weight is 0 or 1.
            lo_row, hi_row = a[i], a[i1]
            out = (1 - wv) * lo_row + wv * hi_row
            out = np.where(wv == 0.0, lo_row, out)
            return np.where(wv == 1.0, hi_row, out)

        dv_lo, dv_hi = self._row_dV_max[i], self._row_dV_max[i1]
        dv_max = np.where(w == 0.0, dv_lo, np.where(w == 1.0, dv_hi, np.minimum(dv_lo, dv_hi)))
        return CurveSet(
            thickness_m=t, grid_start=0.0, grid_step=self._step,
            P_values=blend(self.P), P_slopes=blend(self._P_slopes),
            K_values=blend(self.K), K_slopes=blend(self._K_slopes), dV_max=dv_max)
