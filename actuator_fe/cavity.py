"""Deformed cavity volume and its first and second variations (pure kernels).

``V = -(1/3) integral over the cavity wall of (x - x0) . cof(F) N dA``: Nanson's formula
``n da = cof(F) N dA`` maps to the deformed wall, and the minus sign is there because
the reference normal ``N`` of the mesh (scikit-fem's `FacetBasis` normal, the solid's
outward normal) points into the cavity. The origin ``x0`` lies on every symmetry plane
that cuts the cavity, so the open part of a symmetric model's wall adds nothing.

The variations are exact derivatives of this discrete ``V`` with respect to the nodal
displacements of the functions given (full 3-D gradients at the facet points; the
assembly passes each facet's own six P2 functions, since the other four of its element
vanish on the facet with their tangential gradients and so add nothing):

``g = dV/du``: the follower-load vector (pressure times g is the pressure's work).
``H = d2V/du2``: the load stiffness, symmetric.

With ``c = cof(F) N`` and ``dc_i/dF_kL = e_ikm e_JLN F_mN N_J =: M_ikL``,
``dV = -(1/3) int [du . c + x_i M_ikL dF_kL]`` and
``d2V = -(1/3) int [du_i M_ikL DF_kL + Du_i M_ikL dF_kL + x_i e_ikm e_JLN N_J dF_kL DF_mN]``.
"""

from __future__ import annotations

import numpy as np

from actuator_fe.kernels import stiffness_uu
from actuator_fe.materials import cofactor

__all__ = ["LEVI_CIVITA", "cavity_volume_terms"]

LEVI_CIVITA = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    LEVI_CIVITA[_i, _j, _k] = 1.0
    LEVI_CIVITA[_i, _k, _j] = -1.0


def cavity_volume_terms(values, grads, nodal_u, X, normals, dA, origin, order: int = 2):
    """Volume of the cavity and, on request, its variations, facet by facet.

    Parameters
    ----------
    values : ndarray, shape (nb, nf, nq)
        Scalar shape-function values at the facet points (nb functions per facet).
    grads : ndarray, shape (nb, 3, nf, nq)
        Their reference gradients [1/m].
    nodal_u : ndarray, shape (nb, 3, nf)
        Nodal displacements of each facet's element [m].
    X : ndarray, shape (3, nf, nq)
        Reference positions of the facet points [m].
    normals : ndarray, shape (3, nf, nq)
        Reference unit normals, pointing into the cavity.
    dA : ndarray, shape (nf, nq)
        Reference area weights [m^2].
    origin : ndarray, shape (3,)
        ``x0`` [m].
    order : {0, 1, 2}
        0: volume only; 1: plus ``g``; 2: plus ``g`` and ``H``.

    Returns
    -------
    volume : float
        Cavity volume of the modelled part [m^3].
    g : ndarray, shape (nf, nb, 3) or None
        Element-local first variation [m^2].
    H : ndarray, shape (nf, nb, 3, nb, 3) or None
        Element-local second variation [m].
    """
    u_q = np.einsum("ncf,nfq->cfq", nodal_u, values)
    F = np.einsum("ncf,nJfq->cJfq", nodal_u, grads)
    F[0, 0] += 1.0
    F[1, 1] += 1.0
    F[2, 2] += 1.0
    x = X + u_q - origin[:, None, None]
    c = np.einsum("iJfq,Jfq->ifq", cofactor(F), normals)
    volume = -np.einsum("fq,ifq,ifq->", dA, x, c) / 3.0
    if order == 0:
        return volume, None, None
    w = -dA / 3.0
    # M_ikL = e_ikm e_JLN F_mN N_J
    eN = np.einsum("JLN,Jfq->LNfq", LEVI_CIVITA, normals)
    eF = np.einsum("ikm,mNfq->ikNfq", LEVI_CIVITA, F)
    M = np.einsum("ikNfq,LNfq->ikLfq", eF, eN)
    T = np.einsum("ifq,ikLfq->kLfq", x, M)
    g = (np.einsum("fq,cfq,nfq->fnc", w, c, values)
         + np.einsum("cLfq,nLfq->fnc", w * T, grads))
    if order == 1:
        return volume, g, None
    # first two terms: phi_n M_cdL dphi_mL and its transpose
    Mg = np.einsum("cdLfq,mLfq->cdmfq", M, grads)
    H1 = np.einsum("nfq,cdmfq->fncmd", w * values, Mg)
    H = H1 + H1.transpose(0, 3, 4, 1, 2)
    # third term: dphi_nL x_i e_icd e_JLN N_J dphi_mN (k = c, m = d): a stiffness-like
    # form with the "tangent" Q_cLdN
    xe = np.einsum("ifq,icd->cdfq", x, LEVI_CIVITA)
    Q = xe[:, None, :, None] * eN[None, :, None, :]
    H += stiffness_uu(Q * w, grads).reshape(H.shape)
    return volume, g, H
