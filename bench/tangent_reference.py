"""The fused tangent kernel as it was before the closed-form contraction (sixth
session): the 3x3x3x3 material tangent formed at every point and contracted with the
gradients in two stages. Kept as the in-process reference of ``make bench-assembly``
(same arguments and results as `actuator_fe.kernels.mixed_tangent`).
"""

from __future__ import annotations

import numba
import numpy as np

from actuator_fe.kernels import _cofactor_into


def tensor_tangent(F, p, d1, d2, w, grads, pvalues, iu, ju):
    """The previous kernel through the same element-chunk driver as the package's."""
    c = np.ascontiguousarray
    return _driver(c(F), c(p), c(d1), c(d2), c(w), c(grads), c(pvalues), c(iu), c(ju))


@numba.njit(cache=True)
def _tensor_tangent_range(F, p, d1, d2, w, grads, pvalues, iu, ju, e0, e1, Kuu_out, Kup_out):
    Q = grads.shape[3]
    npair = iu.shape[0]
    A = np.empty((3, 3, 3, 3))
    T = np.empty((3, 3, 3, 10))
    K = np.empty((30, 30))
    FiT = np.empty((3, 3))
    D = np.empty((3, 3))
    cof = np.empty((3, 3))
    for e in range(e0, e1):
        K[:, :] = 0.0
        for q in range(Q):
            f = F[:, :, e, q]
            _cofactor_into(f, cof)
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


# the package's driver (`actuator_fe.kernels._mixed_tangent_numba`) with this kernel: a
# copy, because numba caches a driver only when its kernel is a global, not an argument
@numba.njit(cache=True, parallel=True)
def _driver(F, p, d1, d2, w, grads, pvalues, iu, ju):
    E = grads.shape[2]
    npair = iu.shape[0]
    Kup_out = np.zeros((E, 30, 4))
    Kuu_out = np.zeros((E, npair))
    chunk = 64
    for c in numba.prange((E + chunk - 1) // chunk):
        _tensor_tangent_range(F, p, d1, d2, w, grads, pvalues, iu, ju, c * chunk, min(E, (c + 1) * chunk),
                              Kuu_out, Kup_out)
    return Kuu_out, Kup_out
