"""Compiled element kernels (numba): the displacement-displacement stiffness blocks.

The einsum ``K[e, n c, m d] = sum_q sum_JL dN[n, J] A[c, J, d, L] dN[m, L]`` over
elements and quadrature points is the one hot loop of the assembly; numpy's einsum
and stacked matmul are 5-10x slower on these 30 x 30 blocks than a compiled loop.
Without numba the numpy einsum is used (same result).
"""

from __future__ import annotations

import numpy as np

__all__ = ["stiffness_uu", "mixed_tangent", "HAVE_NUMBA"]

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency of the FE extra in practice
    numba = None

HAVE_NUMBA = numba is not None


def _stiffness_uu_numpy(Aw, grads):
    T = np.einsum("cJdLeq,mLeq->cJdmeq", Aw, grads)
    return np.einsum("cJdmeq,nJeq->encmd", T, grads).reshape(grads.shape[2], 30, 30)


if numba is not None:
    @numba.njit(cache=True, fastmath=False)
    def _stiffness_uu_numba(Aw, grads):  # pragma: no cover - compiled
        E = grads.shape[2]
        Q = grads.shape[3]
        K = np.zeros((E, 30, 30))
        T = np.empty((3, 3, 3, 10))
        for e in range(E):
            for q in range(Q):
                for c in range(3):
                    for J in range(3):
                        for d in range(3):
                            for m in range(10):
                                s = 0.0
                                for L in range(3):
                                    s += Aw[c, J, d, L, e, q] * grads[m, L, e, q]
                                T[c, J, d, m] = s
                for n in range(10):
                    g0 = grads[n, 0, e, q]
                    g1 = grads[n, 1, e, q]
                    g2 = grads[n, 2, e, q]
                    for c in range(3):
                        row = 3 * n + c
                        for m in range(10):
                            for d in range(3):
                                K[e, row, 3 * m + d] += (g0 * T[c, 0, d, m] + g1 * T[c, 1, d, m]
                                                         + g2 * T[c, 2, d, m])
        return K


def stiffness_uu(Aw: np.ndarray, grads: np.ndarray) -> np.ndarray:
    """Element stiffness blocks of the P2 displacement.

    Parameters
    ----------
    Aw : ndarray, shape (3, 3, 3, 3, E, Q)
        Material tangent ``dP_iJ/dF_kL`` times the quadrature weights [Pa m^3].
    grads : ndarray, shape (10, 3, E, Q)
        Scalar P2 shape-function gradients [1/m].

    Returns
    -------
    ndarray, shape (E, 30, 30)
        Local dof ``3 n + c`` (node n, component c) [N/m].
    """
    if numba is None:
        return _stiffness_uu_numpy(Aw, grads)
    return _stiffness_uu_numba(np.ascontiguousarray(Aw), np.ascontiguousarray(grads))


if numba is not None:
    @numba.njit(cache=True)
    def _mixed_tangent_numba(F, p, d1, d2, w, grads, pvalues, iu, ju):  # pragma: no cover - compiled
        E = grads.shape[2]
        Q = grads.shape[3]
        npair = iu.shape[0]
        Kup_out = np.zeros((E, 30, 4))
        Kuu_out = np.zeros((E, npair))
        A = np.empty((3, 3, 3, 3))
        T = np.empty((3, 3, 3, 10))
        K = np.empty((30, 30))
        FiT = np.empty((3, 3))
        D = np.empty((3, 3))
        cof = np.empty((3, 3))
        for e in range(E):
            K[:, :] = 0.0
            for q in range(Q):
                f = F[:, :, e, q]
                cof[0, 0] = f[1, 1] * f[2, 2] - f[1, 2] * f[2, 1]
                cof[0, 1] = f[1, 2] * f[2, 0] - f[1, 0] * f[2, 2]
                cof[0, 2] = f[1, 0] * f[2, 1] - f[1, 1] * f[2, 0]
                cof[1, 0] = f[0, 2] * f[2, 1] - f[0, 1] * f[2, 2]
                cof[1, 1] = f[0, 0] * f[2, 2] - f[0, 2] * f[2, 0]
                cof[1, 2] = f[0, 1] * f[2, 0] - f[0, 0] * f[2, 1]
                cof[2, 0] = f[0, 1] * f[1, 2] - f[0, 2] * f[1, 1]
                cof[2, 1] = f[0, 2] * f[1, 0] - f[0, 0] * f[1, 2]
                cof[2, 2] = f[0, 0] * f[1, 1] - f[0, 1] * f[1, 0]
                J = f[0, 0] * cof[0, 0] + f[0, 1] * cof[0, 1] + f[0, 2] * cof[0, 2]
                I1 = 0.0
                for i in range(3):
                    for j in range(3):
                        FiT[i, j] = cof[i, j] / J
                        I1 += f[i, j] * f[i, j]
                a = 1.0 / np.cbrt(J) ** 2
                for i in range(3):
                    for j in range(3):
                        D[i, j] = a * (2.0 * f[i, j] - (2.0 / 3.0) * I1 * FiT[i, j])
                wq = w[e, q]
                c1 = a * d1[e, q] * wq
                c2 = d2[e, q] * wq
                cp = p[e, q] * J * wq
                for i in range(3):
                    for jj in range(3):
                        for k in range(3):
                            for L in range(3):
                                v = (c2 * D[i, jj] * D[k, L]
                                     + c1 * (-(4.0 / 3.0) * (f[i, jj] * FiT[k, L] + FiT[i, jj] * f[k, L])
                                             + (4.0 / 9.0) * I1 * FiT[i, jj] * FiT[k, L]
                                             + (2.0 / 3.0) * I1 * FiT[i, L] * FiT[k, jj])
                                     + cp * (FiT[i, jj] * FiT[k, L] - FiT[i, L] * FiT[k, jj]))
                                if i == k and jj == L:
                                    v += 2.0 * c1
                                A[i, jj, k, L] = v
                for c in range(3):
                    for jj in range(3):
                        for d in range(3):
                            for m in range(10):
                                T[c, jj, d, m] = (A[c, jj, d, 0] * grads[m, 0, e, q] + A[c, jj, d, 1] * grads[m, 1, e, q]
                                                  + A[c, jj, d, 2] * grads[m, 2, e, q])
                for n in range(10):
                    g0 = grads[n, 0, e, q]
                    g1 = grads[n, 1, e, q]
                    g2 = grads[n, 2, e, q]
                    for c in range(3):
                        row = 3 * n + c
                        for m in range(n, 10):
                            for d in range(3):
                                K[row, 3 * m + d] += g0 * T[c, 0, d, m] + g1 * T[c, 1, d, m] + g2 * T[c, 2, d, m]
                        # coupling: cof_cJ dN_nJ N_a w
                        s = (cof[c, 0] * g0 + cof[c, 1] * g1 + cof[c, 2] * g2) * wq
                        for b in range(4):
                            Kup_out[e, row, b] += s * pvalues[b, e, q]
            for k in range(npair):
                Kuu_out[e, k] = K[iu[k], ju[k]]  # row node <= column node: computed
        return Kuu_out, Kup_out


def mixed_tangent(F, p, d1, d2, w, grads, pvalues, iu, ju):
    """Fused material tangent and element blocks of the mixed formulation.

    For energies ``W = psi(I1bar) + p (J - 1)`` the tangent is
    ``psi'' D (x) D + psi' dD/dF + p J (F^-T (x) F^-T - F^-T_iL F^-T_kJ)`` with
    ``D = dI1bar/dF``; it is formed point by point and contracted at once, never
    stored (the numpy path stores it: `point_response`).

    Parameters
    ----------
    F : ndarray, shape (3, 3, E, Q)
    p : ndarray, shape (E, Q)
        Pressure field [Pa].
    d1, d2 : ndarray, shape (E, Q)
        ``psi'(I1bar)``, ``psi''(I1bar)`` [Pa].
    w : ndarray, shape (E, Q)
        Quadrature weights [m^3].
    grads : ndarray, shape (10, 3, E, Q)
    pvalues : ndarray, shape (4, E, Q)
    iu, ju : ndarray of int, shape (npair,)
        Local (row, column) pairs wanted from the 30 x 30 block, row <= column.

    Returns
    -------
    kuu : ndarray, shape (E, npair)
    kup : ndarray, shape (E, 30, 4)
    """
    c = np.ascontiguousarray
    return _mixed_tangent_numba(c(F), c(p), c(d1), c(d2), c(w), c(grads), c(pvalues), c(iu), c(ju))


if numba is not None:
    @numba.njit(cache=True)
    def _scatter_add_numba(data, values, keep, pos):  # pragma: no cover - compiled
        for k in range(keep.shape[0]):
            data[pos[k]] += values[keep[k]]


def scatter_add(data: np.ndarray, values: np.ndarray, keep: np.ndarray, pos: np.ndarray) -> None:
    """``data[pos] += values.ravel()[keep]`` with repeated ``pos`` summed, in place."""
    flat = np.ascontiguousarray(values).reshape(-1)
    if numba is None:
        data += np.bincount(pos, weights=flat[keep], minlength=data.size)
    else:
        _scatter_add_numba(data, flat, keep, pos)
