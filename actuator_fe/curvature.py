"""Bending curvature of the actuator from its deformed bottom edge.

Pratt's algebraic circle fit: the circle ``A (x^2 + z^2) + B x + C z + D = 0`` under the
constraint ``B^2 + C^2 - 4 A D = 1`` minimises the algebraic residual. On the fitted
circle the gradient of the implicit function has unit length, so ``2 A`` is the signed
curvature directly; a straight line is ``A = 0`` and the fit stays well-conditioned as
the curvature goes to zero (a geometric fit's radius would diverge).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["fit_circle_curvature"]


def fit_circle_curvature(x: np.ndarray, z: np.ndarray) -> float:
    """Signed curvature [1/m] of the least-squares circle through points of a plane curve.

    Parameters
    ----------
    x, z : ndarray, shape (n,)
        Point coordinates in the bending plane [m], ordered along the curve (n >= 3).

    Returns
    -------
    float
        Curvature [1/m]; positive when the curve turns clockwise in the (x, z) plane
        seen with x to the right and z up, i.e. when an edge that starts along +x bends
        towards -z (the PneuNet bending towards its bottom layer). Zero for a line.
    """
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    if x.shape != z.shape or x.ndim != 1 or x.size < 3:
        raise ValueError("fit_circle_curvature: `x` and `z` must be 1-D of equal length >= 3")
    # centre and scale for conditioning; curvature scales back by 1/scale
    xc, zc = x.mean(), z.mean()
    scale = np.sqrt(np.mean((x - xc) ** 2 + (z - zc) ** 2))
    if not scale > 0:
        raise ValueError("fit_circle_curvature: the points coincide")
    u, v = (x - xc) / scale, (z - zc) / scale
    Z = np.column_stack([u * u + v * v, u, v, np.ones_like(u)])
    M = Z.T @ Z / u.size
    N = np.array([[0.0, 0, 0, -2], [0, 1, 0, 0], [0, 0, 1, 0], [-2, 0, 0, 0]])
    eta, vecs = scipy.linalg.eig(M, N)
    eta = np.real(eta)
    vecs = np.real(vecs)
    norms = np.einsum("ik,ij,jk->k", vecs, N, vecs)
    ok = np.isfinite(eta) & (norms > 0)
    if not ok.any():
        raise ValueError("fit_circle_curvature: degenerate point set")
    k = np.flatnonzero(ok)[np.argmin(np.abs(eta[ok]))]
    A, B, C, D = vecs[:, k] / np.sqrt(norms[k])
    # orient: the unit normal (2A u + B, 2A v + C) at the first point must be the left
    # normal of the direction of travel; then 2A is the clockwise-positive curvature.
    t = np.array([u[1] - u[0], v[1] - v[0]])
    left = np.array([-t[1], t[0]])
    n0 = np.array([2 * A * u[0] + B, 2 * A * v[0] + C])
    if n0 @ left < 0:
        A = -A
    return float(2.0 * A / scale)
