"""Compiled element kernels (numba): the displacement-displacement stiffness block.

The einsum ``K[e, n c, m d] = sum_q sum_JL dN[n, J] A[c, J, d, L] dN[m, L]`` over
elements and quadrature points is the one hot loop of the assembly; numpy's einsum
and stacked matmul are 5-10x slower on these 30 x 30 blocks than a compiled loop.
Without numba the numpy einsum is used (same result).
"""

from __future__ import annotations

import numpy as np

__all__ = ["stiffness_uu"]

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency of the FE extra in practice
    numba = None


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
