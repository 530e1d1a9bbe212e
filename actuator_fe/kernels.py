"""Compiled element kernels (numba): stiffness blocks and the cavity-volume terms.

The einsum ``K[e, n c, m d] = sum_q sum_JL dN[n, J] A[c, J, d, L] dN[m, L]`` over
elements and quadrature points is the hot loop of the assembly; numpy's einsum and
stacked matmul are 5-10x slower on these 30 x 30 blocks than a compiled loop. The
cavity's volume, follower-load vector and load stiffness (`cavity_terms`, the same
algebra as `actuator_fe.cavity.cavity_volume_terms`) are compiled too. The fused
tangent and the cavity kernel run in parallel over chunks of elements / facets with
numba's threads (``NUMBA_NUM_THREADS``; the library build sets one per worker).
Measured on the coarse t = 2.9 mm actuator (24.5k unknowns, 2 cores, idle machine):
one tangent evaluation 0.093 s before, 0.060 s compiled on one thread, 0.053 s on
two; one residual evaluation 0.023 s -> 0.014 s. Without numba the numpy einsums are
used (same result). Since the seventh session the fused tangent contracts the
material tangent in closed form instead of forming it (`mixed_tangent`). Since the
twenty-ninth session it runs over batches of `LANES` elements in its innermost loops,
which LLVM vectorises: a tangent from kept point data took 0.68x (`coarse`) and 0.72x
(`library`) the time on two threads (docs/fe-convergence.md).
"""

from __future__ import annotations

import numpy as np

__all__ = ["stiffness_uu", "mixed_tangent", "cavity_terms", "scatter_add", "scatter_bounds", "kinematics",
           "mixed_residual", "HAVE_NUMBA"]

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency of the FE extra in practice
    numba = None

HAVE_NUMBA = numba is not None

if numba is not None:
    from actuator_fe.materials import cofactor_into

    #: The cofactor formula of `actuator_fe.materials`, compiled for the kernels below.
    _cofactor_into = numba.njit(cache=True, inline="always")(cofactor_into)


def _stiffness_uu_numpy(Aw, grads):
    T = np.einsum("cJdLeq,mLeq->cJdmeq", Aw, grads)
    nb = grads.shape[0]
    return np.einsum("cJdmeq,nJeq->encmd", T, grads).reshape(grads.shape[2], 3 * nb, 3 * nb)


if numba is not None:
    @numba.njit(cache=True, fastmath=False)
    def _stiffness_uu_numba(Aw, grads):  # pragma: no cover - compiled
        nb = grads.shape[0]
        E = grads.shape[2]
        Q = grads.shape[3]
        K = np.zeros((E, 3 * nb, 3 * nb))
        T = np.empty((3, 3, 3, nb))
        for e in range(E):
            for q in range(Q):
                for c in range(3):
                    for J in range(3):
                        for d in range(3):
                            for m in range(nb):
                                s = 0.0
                                for L in range(3):
                                    s += Aw[c, J, d, L, e, q] * grads[m, L, e, q]
                                T[c, J, d, m] = s
                for n in range(nb):
                    g0 = grads[n, 0, e, q]
                    g1 = grads[n, 1, e, q]
                    g2 = grads[n, 2, e, q]
                    for c in range(3):
                        row = 3 * n + c
                        for m in range(nb):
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
    grads : ndarray, shape (nb, 3, E, Q)
        Scalar shape-function gradients [1/m] (nb = 10 for the P2 tetrahedron).

    Returns
    -------
    ndarray, shape (E, 3 nb, 3 nb)
        Local dof ``3 n + c`` (node n, component c) [N/m].
    """
    if numba is None:
        return _stiffness_uu_numpy(Aw, grads)
    return _stiffness_uu_numba(np.ascontiguousarray(Aw), np.ascontiguousarray(grads))


#: Elements per SIMD batch of `mixed_tangent`: its sums run over the batch's elements
#: in the innermost loop, which LLVM vectorises (from 16 on: shorter loops count as too
#: short for its runtime alias checks).
LANES = 32


if numba is not None:
    _U = np.uint64  # unsigned offsets: numba adds no negative-index wraparound to them

    # fastmath without nnan/ninf: contraction and reassociation only (the rounding
    # differs from the plain loops by a few ulp; the results stay deterministic)
    @numba.njit(cache=True, fastmath={"contract", "reassoc", "arcp", "nsz"})
    def _mixed_tangent_batches(F, p, d1, d2, w, grads, pvalues, iu, ju, b0, b1, Kuu_out, Kup_out):  # pragma: no cover
        # The tangent dP_cJ/dF_dL contracted with the gradients in closed form: with
        # b_nc = g_n . F_c, h_nc = g_n . F^-T_c (rows c of F and F^-T) and
        # gg_nm = g_n . g_m, block (n c, m d) of the element matrix is, per point,
        #   u_nc b_md + v_nc h_md + beta h_nd h_mc + 2 c1 gg_nm delta_cd
        # (u, v linear in b, h), so no 3x3x3x3 tangent is formed; see mixed_tangent.
        # Every array below holds one value per element of a batch of LANES (the last
        # index), so each arithmetic loop runs over the batch; a missing element of the
        # last batch repeats the last element.
        L = LANES
        LL = _U(LANES)
        E = grads.shape[2]
        Q = grads.shape[3]
        npair = iu.shape[0]
        K = np.empty(900 * L)  # (30, 30, L): rows of the block upper triangle of nodes
        Kup = np.empty(120 * L)  # (30, 4, L)
        Ft = np.empty((9, Q, L))
        Gt = np.empty((30, Q, L))
        Pt = np.empty((4, Q, L))
        wt = np.empty((Q, L))
        d1t = np.empty((Q, L))
        d2t = np.empty((Q, L))
        pt = np.empty((Q, L))
        FiT = np.empty((9, L))
        Jv = np.empty(L)
        I1v = np.empty(L)
        av = np.empty(L)
        b = np.empty(30 * L)
        h = np.empty(30 * L)
        u = np.empty(30 * L)
        v = np.empty(30 * L)
        gg = np.empty(10 * L)
        mbb = np.empty(L)
        mbh = np.empty(L)
        mhh = np.empty(L)
        beta = np.empty(L)
        twice_c1 = np.empty(L)
        sv = np.empty(L)
        three, thirty, ten, four = _U(3), _U(30), _U(10), _U(4)
        for bt in range(b0, b1):
            e0 = bt * L
            for lane in range(L):  # the batch's point data, lanes last
                e = min(e0 + lane, E - 1)
                for i in range(3):
                    for j in range(3):
                        for q in range(Q):
                            Ft[3 * i + j, q, lane] = F[i, j, e, q]
                for n in range(10):
                    for c in range(3):
                        for q in range(Q):
                            Gt[3 * n + c, q, lane] = grads[n, c, e, q]
                for fa in range(4):
                    for q in range(Q):
                        Pt[fa, q, lane] = pvalues[fa, e, q]
                for q in range(Q):
                    wt[q, lane] = w[e, q]
                    d1t[q, lane] = d1[e, q]
                    d2t[q, lane] = d2[e, q]
                    pt[q, lane] = p[e, q]
            K[:] = 0.0
            Kup[:] = 0.0
            for q in range(Q):
                # F^-T = cof(F) / J: `cofactor_into`'s formula, written out per lane so that
                # this loop over the batch vectorises
                for lane in range(L):
                    f0, f1, f2 = Ft[0, q, lane], Ft[1, q, lane], Ft[2, q, lane]
                    f3, f4, f5 = Ft[3, q, lane], Ft[4, q, lane], Ft[5, q, lane]
                    f6, f7, f8 = Ft[6, q, lane], Ft[7, q, lane], Ft[8, q, lane]
                    k0 = f4 * f8 - f5 * f7
                    k1 = f5 * f6 - f3 * f8
                    k2 = f3 * f7 - f4 * f6
                    J = f0 * k0 + f1 * k1 + f2 * k2
                    inv_J = 1.0 / J
                    FiT[0, lane] = k0 * inv_J
                    FiT[1, lane] = k1 * inv_J
                    FiT[2, lane] = k2 * inv_J
                    FiT[3, lane] = (f2 * f7 - f1 * f8) * inv_J
                    FiT[4, lane] = (f0 * f8 - f2 * f6) * inv_J
                    FiT[5, lane] = (f1 * f6 - f0 * f7) * inv_J
                    FiT[6, lane] = (f1 * f5 - f2 * f4) * inv_J
                    FiT[7, lane] = (f2 * f3 - f0 * f5) * inv_J
                    FiT[8, lane] = (f0 * f4 - f1 * f3) * inv_J
                    I1v[lane] = (f0 * f0 + f1 * f1 + f2 * f2 + f3 * f3 + f4 * f4 + f5 * f5
                                 + f6 * f6 + f7 * f7 + f8 * f8)
                    Jv[lane] = J
                for lane in range(L):  # a call: kept out of the vectorised loops
                    r = np.cbrt(Jv[lane])
                    av[lane] = 1.0 / (r * r)
                for lane in range(L):
                    J, a, I1, wq = Jv[lane], av[lane], I1v[lane], wt[q, lane]
                    c1 = a * d1t[q, lane] * wq
                    s2 = d2t[q, lane] * wq * a * a
                    cp = pt[q, lane] * J * wq
                    # c2 D(x)D with D = a (2 F - 2/3 I1 F^-T), the F(x)F^-T terms and the
                    # F^-T(x)F^-T terms, written in b and h
                    mbb[lane] = 4.0 * s2
                    mbh[lane] = -(4.0 / 3.0) * (s2 * I1 + c1)
                    mhh[lane] = (4.0 / 9.0) * I1 * (s2 * I1 + c1) + cp
                    beta[lane] = (2.0 / 3.0) * c1 * I1 - cp  # the F^-T_cL F^-T_dJ term
                    twice_c1[lane] = 2.0 * c1
                    sv[lane] = J * wq
                for n in range(10):
                    for c in range(3):
                        i = 3 * n + c
                        for lane in range(L):
                            g0, g1, g2 = Gt[3 * n, q, lane], Gt[3 * n + 1, q, lane], Gt[3 * n + 2, q, lane]
                            bi = g0 * Ft[3 * c, q, lane] + g1 * Ft[3 * c + 1, q, lane] + g2 * Ft[3 * c + 2, q, lane]
                            hi = g0 * FiT[3 * c, lane] + g1 * FiT[3 * c + 1, lane] + g2 * FiT[3 * c + 2, lane]
                            b[i * L + lane] = bi
                            h[i * L + lane] = hi
                            u[i * L + lane] = mbb[lane] * bi + mbh[lane] * hi
                            v[i * L + lane] = mbh[lane] * bi + mhh[lane] * hi
                for n in range(ten):
                    on = three * n * LL
                    for m in range(n, ten):
                        for lane in range(LL):
                            gg[m * LL + lane] = twice_c1[lane] * (Gt[3 * n, q, lane] * Gt[3 * m, q, lane]
                                                                  + Gt[3 * n + 1, q, lane] * Gt[3 * m + 1, q, lane]
                                                                  + Gt[3 * n + 2, q, lane] * Gt[3 * m + 2, q, lane])
                    for c in range(three):
                        i = three * n + c
                        oi = i * LL
                        for m in range(n, ten):  # row node <= column node: computed
                            j = three * m
                            oj = j * LL
                            oc = (j + c) * LL
                            k0 = (i * thirty + j) * LL
                            for lane in range(LL):
                                ui, vi, bh = u[oi + lane], v[oi + lane], beta[lane] * h[oc + lane]
                                K[k0 + lane] += ui * b[oj + lane] + vi * h[oj + lane] + bh * h[on + lane]
                                K[k0 + LL + lane] += (ui * b[oj + LL + lane] + vi * h[oj + LL + lane]
                                                      + bh * h[on + LL + lane])
                                K[k0 + LL + LL + lane] += (ui * b[oj + LL + LL + lane] + vi * h[oj + LL + LL + lane]
                                                           + bh * h[on + LL + LL + lane])
                            kc = k0 + c * LL
                            og = m * LL
                            for lane in range(LL):
                                K[kc + lane] += gg[og + lane]
                        # coupling: cof_cJ dN_nJ N_a w = J h_nc N_a w
                        for fa in range(four):
                            oa = (i * four + fa) * LL
                            for lane in range(LL):
                                Kup[oa + lane] += sv[lane] * h[oi + lane] * Pt[fa, q, lane]
            for lane in range(min(L, E - e0)):
                e = e0 + lane
                for k in range(npair):
                    Kuu_out[e, k] = K[(iu[k] * 30 + ju[k]) * L + lane]
                for i in range(30):
                    for fa in range(4):
                        Kup_out[e, i, fa] = Kup[(4 * i + fa) * L + lane]

    # the kernel is a global here, not an argument: numba cannot cache a function that
    # takes another compiled function as an argument (it then recompiled this driver in
    # every process: 2.1-2.5 s at the first tangent)
    @numba.njit(cache=True, parallel=True)
    def _mixed_tangent_numba(F, p, d1, d2, w, grads, pvalues, iu, ju):  # pragma: no cover
        E = grads.shape[2]
        nb = (E + LANES - 1) // LANES
        Kuu_out = np.empty((E, iu.shape[0]))
        Kup_out = np.empty((E, 30, 4))
        per = 2  # batches per task: scratch arrays are allocated once per task
        for t in numba.prange((nb + per - 1) // per):
            _mixed_tangent_batches(F, p, d1, d2, w, grads, pvalues, iu, ju, t * per, min(nb, (t + 1) * per),
                                   Kuu_out, Kup_out)
        return Kuu_out, Kup_out


def mixed_tangent(F, p, d1, d2, w, grads, pvalues, iu, ju):
    """Fused material tangent and element blocks of the mixed formulation.

    For energies ``W = psi(I1bar) + p (J - 1)`` the tangent is
    ``psi'' D (x) D + psi' dD/dF + p J (F^-T (x) F^-T - F^-T_iL F^-T_kJ)`` with
    ``D = dI1bar/dF``. It is never formed: every term is a product of the
    gradients contracted with rows of F and F^-T (``b_nc = dN_n . F_c``,
    ``h_nc = dN_n . F^-T_c``) or with each other, so a block entry costs three
    multiply-adds per point instead of the two-stage contraction of a 3x3x3x3
    tensor (in the seventh session 0.58-0.61x the time of that kernel on the `library`
    Ecoflex part, same results to 5e-16; `make bench-assembly` times both). The sums run over batches of
    `LANES` elements in their innermost loops, which the compiler vectorises. The
    numpy path stores the tangent: `point_response`.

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
    @numba.njit(cache=True, parallel=True)
    def _kinematics_numba(U, nodes, grads, pnodal, pvalues):  # pragma: no cover - compiled
        E = grads.shape[2]
        Q = grads.shape[3]
        F = np.empty((3, 3, E, Q))
        J = np.empty((E, Q))
        i1bar = np.empty((E, Q))
        p = np.empty((E, Q))
        for e in numba.prange(E):
            for q in range(Q):
                for i in range(3):
                    for k in range(3):
                        s = 1.0 if i == k else 0.0
                        for n in range(10):
                            s += U[nodes[n, e], i] * grads[n, k, e, q]
                        F[i, k, e, q] = s
                det = (F[0, 0, e, q] * (F[1, 1, e, q] * F[2, 2, e, q] - F[1, 2, e, q] * F[2, 1, e, q])
                       - F[0, 1, e, q] * (F[1, 0, e, q] * F[2, 2, e, q] - F[1, 2, e, q] * F[2, 0, e, q])
                       + F[0, 2, e, q] * (F[1, 0, e, q] * F[2, 1, e, q] - F[1, 1, e, q] * F[2, 0, e, q]))
                J[e, q] = det
                I1 = 0.0
                for i in range(3):
                    for k in range(3):
                        I1 += F[i, k, e, q] * F[i, k, e, q]
                i1bar[e, q] = I1 / np.cbrt(det) ** 2 if det > 0 else np.nan
                s = 0.0
                for a in range(pvalues.shape[0]):
                    s += pnodal[e, a] * pvalues[a, e, q]
                p[e, q] = s
        return F, J, i1bar, p

    @numba.njit(cache=True, parallel=True)
    def _mixed_residual_numba(F, J, p, d1, w, grads, pvalues, inv_k):  # pragma: no cover - compiled
        E = grads.shape[2]
        Q = grads.shape[3]
        ru = np.zeros((E, 30))
        rp = np.zeros((E, pvalues.shape[0]))
        for e in numba.prange(E):
            f = np.empty((3, 3))
            cof = np.empty((3, 3))
            P = np.empty((3, 3))
            for q in range(Q):
                for i in range(3):
                    for k in range(3):
                        f[i, k] = F[i, k, e, q]
                _cofactor_into(f, cof)
                det = J[e, q]
                I1 = 0.0
                for i in range(3):
                    for k in range(3):
                        I1 += f[i, k] * f[i, k]
                a = 1.0 / np.cbrt(det) ** 2
                wq = w[e, q]
                c1 = d1[e, q] * a * wq
                cp = p[e, q] * wq
                for i in range(3):
                    for k in range(3):
                        # d1 dI1bar/dF + p cof, times the weight
                        P[i, k] = c1 * (2.0 * f[i, k] - (2.0 / 3.0) * I1 * cof[i, k] / det) + cp * cof[i, k]
                for n in range(10):
                    for i in range(3):
                        ru[e, 3 * n + i] += (P[i, 0] * grads[n, 0, e, q] + P[i, 1] * grads[n, 1, e, q]
                                             + P[i, 2] * grads[n, 2, e, q])
                g = (det - 1.0 - p[e, q] * inv_k) * wq
                for b in range(pvalues.shape[0]):
                    rp[e, b] += g * pvalues[b, e, q]
        return ru, rp


def kinematics(U, nodes, grads, pnodal, pvalues):
    """F, J, I1bar and the pressure field at the quadrature points (compiled).

    Parameters
    ----------
    U : ndarray, shape (n_nodes, 3)
        Nodal displacements [m].
    nodes : ndarray of int, shape (10, E)
        P2 node of each local function.
    grads : ndarray, shape (10, 3, E, Q)
    pnodal : ndarray, shape (E, 4)
        Element pressure dofs [Pa].
    pvalues : ndarray, shape (4, E, Q)

    Returns
    -------
    F : ndarray, shape (3, 3, E, Q); J, i1bar, p : ndarray, shape (E, Q)
        ``i1bar`` is NaN where ``J <= 0``.
    """
    c = np.ascontiguousarray
    return _kinematics_numba(c(U), c(nodes), c(grads), c(pnodal), c(pvalues))


def mixed_residual(F, J, p, d1, w, grads, pvalues, inverse_bulk_modulus):
    """Element residuals of the mixed formulation (compiled), for energies
    ``psi(I1bar) + p (J - 1) - p^2 / (2 K)``.

    Returns
    -------
    ru : ndarray, shape (E, 30)
        ``int P : grad N`` with ``P = psi' dI1bar/dF + p cof F`` [N].
    rp : ndarray, shape (E, 4)
        ``int (J - 1 - p/K) N_a`` [m^3].
    """
    c = np.ascontiguousarray
    return _mixed_residual_numba(c(F), c(J), c(p), c(d1), c(w), c(grads), c(pvalues), float(inverse_bulk_modulus))


if numba is not None:
    @numba.njit(cache=True, parallel=True)
    def _scatter_add_numba(data, values, keep, pos, bounds):  # pragma: no cover - compiled
        # chunks of disjoint target ranges (`scatter_bounds`): no two threads write
        # the same entry
        for c in numba.prange(bounds.shape[0] - 1):
            for k in range(bounds[c], bounds[c + 1]):
                data[pos[k]] += values[keep[k]]


def scatter_bounds(pos: np.ndarray, n_chunks: int = 64) -> np.ndarray:
    """Chunk bounds of target-sorted ``pos`` for `scatter_add`: about ``n_chunks``
    equal pieces, each bound moved forward to where the target changes, so that no
    target is split between chunks."""
    pos = np.asarray(pos)
    if pos.size == 0:
        return np.zeros(1, dtype=np.int64)
    if np.any(pos[1:] < pos[:-1]):
        raise ValueError("scatter_bounds: `pos` must be sorted")
    guess = np.linspace(0, pos.size, n_chunks + 1).astype(np.int64)[1:-1]
    # first index whose target differs from the one before the guess
    moved = np.searchsorted(pos, pos[np.maximum(guess - 1, 0)], side="right")
    return np.unique(np.concatenate([[0], moved, [pos.size]])).astype(np.int64)


def scatter_add(data: np.ndarray, values: np.ndarray, keep: np.ndarray, pos: np.ndarray,
                bounds: np.ndarray | None = None) -> None:
    """``data[pos] += values.ravel()[keep]`` with repeated ``pos`` summed, in place.

    With ``bounds`` (chunk k is ``bounds[k]:bounds[k+1]``, the chunks' target ranges
    disjoint, as `scatter_bounds` makes them) the compiled loop runs in parallel over
    the chunks; without, in one chunk."""
    flat = np.ascontiguousarray(values).reshape(-1)
    if numba is None:
        data += np.bincount(pos, weights=flat[keep], minlength=data.size)
    else:
        if bounds is None:
            bounds = np.array([0, keep.shape[0]], dtype=np.int64)
        _scatter_add_numba(data, flat, keep, pos, bounds)


if numba is not None:
    @numba.njit(cache=True, parallel=True)
    def _cavity_terms_numba(values, grads, nodal_u, X, normals, dA, origin, order, iu, ju, hscale):  # pragma: no cover
        # with iu, ju (pairs of local dofs 3 n + c, row <= column) the load stiffness is
        # returned as hscale times those entries, shape (nf, npair); else whole
        nb = values.shape[0]
        nf = values.shape[1]
        Q = values.shape[2]
        npair = iu.shape[0]
        vol_f = np.zeros(nf)
        g = np.zeros((nf, nb, 3))
        full = order >= 2 and npair == 0
        H = np.zeros((nf, nb, 3, nb, 3)) if full else np.zeros((1, nb, 3, nb, 3))
        Hu = np.zeros((nf, npair)) if order >= 2 else np.zeros((1, npair))
        for f in numba.prange(nf):
            # this facet's load stiffness, summed over its points (a stub for order < 2:
            # residual evaluations then zero nothing)
            Hl = np.zeros((nb, 3, nb, 3)) if order >= 2 else np.zeros((1, 1, 1, 1))
            F = np.empty((3, 3))
            cof = np.empty((3, 3))
            x = np.empty(3)
            c = np.empty(3)
            eN = np.empty((3, 3))
            M = np.empty((3, 3, 3))
            T = np.empty((3, 3))
            xe = np.empty((3, 3))
            Gm = np.empty((nb, 3))
            S = np.empty((nb, nb))
            Mg = np.empty((3, 3, nb))
            for q in range(Q):
                for i in range(3):
                    s = 0.0
                    for n in range(nb):
                        s += nodal_u[n, i, f] * values[n, f, q]
                    x[i] = X[i, f, q] + s - origin[i]
                    for J in range(3):
                        s = 0.0
                        for n in range(nb):
                            s += nodal_u[n, i, f] * grads[n, J, f, q]
                        F[i, J] = s + (1.0 if i == J else 0.0)
                _cofactor_into(F, cof)
                N0 = normals[0, f, q]
                N1 = normals[1, f, q]
                N2 = normals[2, f, q]
                for i in range(3):
                    c[i] = cof[i, 0] * N0 + cof[i, 1] * N1 + cof[i, 2] * N2
                vol_f[f] -= dA[f, q] * (x[0] * c[0] + x[1] * c[1] + x[2] * c[2]) / 3.0
                if order == 0:
                    continue
                w = -dA[f, q] / 3.0
                # eN[L, N] = e_JLN N_J
                eN[0, 0] = 0.0
                eN[1, 1] = 0.0
                eN[2, 2] = 0.0
                eN[1, 2] = N0
                eN[2, 1] = -N0
                eN[2, 0] = N1
                eN[0, 2] = -N1
                eN[0, 1] = N2
                eN[1, 0] = -N2
                # M[i, k, L] = e_ikm F_mN eN[L, N]; FeN[m, L] = F_mN eN[L, N]
                for m in range(3):
                    for L in range(3):
                        T[m, L] = F[m, 0] * eN[L, 0] + F[m, 1] * eN[L, 1] + F[m, 2] * eN[L, 2]
                for L in range(3):
                    M[0, 1, L] = T[2, L]
                    M[1, 2, L] = T[0, L]
                    M[2, 0, L] = T[1, L]
                    M[0, 2, L] = -T[1, L]
                    M[1, 0, L] = -T[2, L]
                    M[2, 1, L] = -T[0, L]
                    M[0, 0, L] = 0.0
                    M[1, 1, L] = 0.0
                    M[2, 2, L] = 0.0
                # T[k, L] = x_i M[i, k, L]
                for k in range(3):
                    for L in range(3):
                        T[k, L] = x[0] * M[0, k, L] + x[1] * M[1, k, L] + x[2] * M[2, k, L]
                for n in range(nb):
                    vn = values[n, f, q]
                    for cc in range(3):
                        g[f, n, cc] += w * (c[cc] * vn + T[cc, 0] * grads[n, 0, f, q]
                                            + T[cc, 1] * grads[n, 1, f, q] + T[cc, 2] * grads[n, 2, f, q])
                if order < 2:
                    continue
                # xe[c, d] = x_i e_icd
                xe[0, 0] = 0.0
                xe[1, 1] = 0.0
                xe[2, 2] = 0.0
                xe[1, 2] = x[0]
                xe[2, 1] = -x[0]
                xe[2, 0] = x[1]
                xe[0, 2] = -x[1]
                xe[0, 1] = x[2]
                xe[1, 0] = -x[2]
                # S[n, m] = dphi_nL eN[L, N] dphi_mN; Gm[m, cd..] via M: Mg[c, d, m] = M_cdL dphi_mL
                for n in range(nb):
                    for Nn in range(3):
                        Gm[n, Nn] = (grads[n, 0, f, q] * eN[0, Nn] + grads[n, 1, f, q] * eN[1, Nn]
                                     + grads[n, 2, f, q] * eN[2, Nn])
                for n in range(nb):
                    for m in range(nb):
                        S[n, m] = (Gm[n, 0] * grads[m, 0, f, q] + Gm[n, 1] * grads[m, 1, f, q]
                                   + Gm[n, 2] * grads[m, 2, f, q])
                # Mg[c, d, m] = M_cdL dphi_mL, once per point (not once per row node n)
                for m in range(nb):
                    gm0 = grads[m, 0, f, q]
                    gm1 = grads[m, 1, f, q]
                    gm2 = grads[m, 2, f, q]
                    for cc in range(3):
                        for d in range(3):
                            Mg[cc, d, m] = M[cc, d, 0] * gm0 + M[cc, d, 1] * gm1 + M[cc, d, 2] * gm2
                for n in range(nb):
                    wv = w * values[n, f, q]
                    for m in range(nb):
                        wS = w * S[n, m]
                        for cc in range(3):
                            for d in range(3):
                                h1 = wv * Mg[cc, d, m]
                                Hl[n, cc, m, d] += h1 + wS * xe[cc, d]
                                Hl[m, d, n, cc] += h1
            if order >= 2:
                if full:
                    H[f] = Hl
                else:
                    for k in range(npair):
                        a, b = iu[k], ju[k]
                        Hu[f, k] = hscale * Hl[a // 3, a % 3, b // 3, b % 3]
        # the facets' volumes are summed by the caller: a sum here would be one of numba's
        # parallel reductions, whose rounding depends on the thread count
        return vol_f, g, H, Hu


def cavity_terms(values, grads, nodal_u, X, normals, dA, origin, order, pairs=None, scale=1.0):
    """Compiled `actuator_fe.cavity.cavity_volume_terms` (same arguments and results),
    parallel over the facets.

    With ``pairs = (iu, ju)`` (local dofs ``3 n + c``, row <= column) the load
    stiffness comes back as ``scale`` times just those entries, shape (nf, npair),
    ready for the assembly (no full (nf, 10, 3, 10, 3) array, no gather)."""
    c = np.ascontiguousarray
    if pairs is None:
        iu = ju = np.zeros(0, dtype=np.int64)
    else:
        iu, ju = (np.ascontiguousarray(a, dtype=np.int64) for a in pairs)
    vol_f, g, H, Hu = _cavity_terms_numba(c(values), c(grads), c(nodal_u), c(X), c(normals), c(dA), c(origin),
                                          int(order), iu, ju, float(scale))
    V = float(np.sum(vol_f))
    if order < 2:
        return V, (g if order >= 1 else None), None
    return V, g, (H if pairs is None else Hu)
