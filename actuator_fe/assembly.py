"""Discretisation and vectorised assembly of the bordered mixed u-p-cavity system.

Unknowns (the full state vector ``z``):

- displacement, P2 (Taylor-Hood) on the order-1 tetrahedra: entries ``3 n + c`` for
  P2 node ``n`` (scikit-fem's scalar P2 numbering: vertices, then edges), component c;
- one P1 pressure field per material subdomain, numbered on that subdomain's vertices
  only, so the pressure is discontinuous across a material interface;
- the cavity pressure ``p_c`` [Pa], the last entry.

The stationarity conditions of the Lagrangian
``L = sum_materials int [W_iso(F) + p (J - 1) - p^2/(2K)] dV - p_c (V(u) - V_target)``
are the residual; its Hessian is the bordered, symmetric (indefinite) matrix
``[[K_uu - p_c H, K_up, -g], [K_pu, K_pp, 0], [-g^T, 0, 0]]``. Displacement components
fixed by the clamp and the symmetry planes are removed from the system.

Element quantities are computed for all elements and quadrature points at once with
einsum; the sparsity pattern (upper triangle with every diagonal entry, as PARDISO's
symmetric mode wants) and the map from element entries to it are computed once.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from actuator_fe.cavity import cavity_volume_terms
from actuator_fe.kernels import (HAVE_NUMBA, cavity_terms, kinematics, mixed_residual, mixed_tangent, scatter_add,
                                 scatter_bounds, stiffness_uu)
from actuator_fe.materials import Gent, determinant, gent_lock_fraction, point_response

__all__ = ["SparsityPattern", "MixedProblem", "Evaluation"]


class SparsityPattern:
    """Upper-triangular CSR pattern of a symmetric matrix with a scatter map per block.

    Parameters
    ----------
    n : int
        Matrix size.
    blocks : list of (rows, cols)
        Per block, global indices of shape ``(nblock, npairs)`` of the entries that its
        values will have; ``-1`` marks an entry to drop (a constrained dof).
    """

    def __init__(self, n: int, blocks):
        self.n = n
        keys, self._keep = [], []
        for rows, cols in blocks:
            rows = np.asarray(rows).ravel()
            cols = np.asarray(cols).ravel()
            keep = np.flatnonzero((rows >= 0) & (cols >= 0))
            r, c = rows[keep], cols[keep]
            lo, hi = np.minimum(r, c), np.maximum(r, c)
            keys.append(lo.astype(np.int64) * n + hi)
            self._keep.append(keep)
        diag = np.arange(n, dtype=np.int64)
        allkeys = np.concatenate(keys + [diag * n + diag])
        uniq, inverse = np.unique(allkeys, return_inverse=True)
        self.nnz = uniq.size
        rows = (uniq // n).astype(np.int32)
        self.indices = (uniq % n).astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))]).astype(np.int32)
        # each block's entries sorted by target (stable: a target sums its contributions
        # in source order, the rounding of a sequential scatter), in chunks of disjoint
        # target ranges that are scattered in parallel
        self._pos, self._bounds, start = [], [], 0
        for b, k in enumerate(keys):
            pos = inverse[start:start + k.size]
            order = np.argsort(pos, kind="stable")
            self._keep[b] = self._keep[b][order]
            self._pos.append(pos[order])
            self._bounds.append(scatter_bounds(self._pos[-1]))
            start += k.size

    def assemble(self, values) -> sp.csr_matrix:
        """Sum the blocks' values (same shapes as their index arrays) into the pattern.

        The matrix shares the pattern's (sorted, duplicate-free) index arrays, so a
        solver can recognise the pattern by identity; do not modify them."""
        data = np.zeros(self.nnz)
        for vals, keep, pos, bounds in zip(values, self._keep, self._pos, self._bounds):
            if vals is None:
                continue
            scatter_add(data, np.asarray(vals, dtype=float), keep, pos, bounds)
        A = sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n), copy=False)
        A.has_canonical_format = True  # sorted and duplicate-free by construction (np.unique)
        return A


@dataclass
class _Part:
    """Quadrature data of one material subdomain."""

    name: str
    material: object
    elements: np.ndarray  # (E,)
    grads: np.ndarray  # (10, 3, E, Q) scalar P2 gradients [1/m]
    pvalues: np.ndarray  # (4, E, Q) P1 pressure shape functions
    dx: np.ndarray  # (E, Q) quadrature weights [m^3]
    nodes: np.ndarray  # (10, E) scalar P2 node of each local function
    udofs: np.ndarray  # (E, 30) full-vector indices of the local displacement dofs
    pdofs: np.ndarray  # (E, 4) full-vector indices of the local pressure dofs
    kpp_upper: np.ndarray  # (E, 10) upper-triangle entries of the constant pressure-pressure block


@dataclass
class Evaluation:
    """Residual and optionally tangent of the bordered system at a state.

    Attributes
    ----------
    residual : ndarray, shape (n_free,)
        Residual on the free unknowns (forces [N], pressure equations [m^3], volume [m^3]).
    matrix : scipy.sparse.csr_matrix or None
        Upper triangle of the symmetric tangent on the free unknowns.
    volume : float
        Cavity volume of the modelled part [m^3].
    admissible : bool
        J > 0 at every quadrature point and the Gent limit not reached.
    min_J : float
        Smallest J at the quadrature points.
    gent_fraction : float
        Largest ``(I1bar - 3)/Jm`` over the Gent subdomains.
    energy : float
        The Lagrangian ``L`` (module docstring) at the state [J]; its gradient is the
        residual. NaN when inadmissible.
    """

    residual: np.ndarray
    matrix: object
    volume: float
    admissible: bool
    min_J: float
    gent_fraction: float
    energy: float = np.nan
    # per material part, (F, p, d1, d2) at the quadrature points of a residual-only
    # evaluation (compiled kernels), from which
    # `MixedProblem.with_tangent` forms the matrix without evaluating the state again
    points: tuple | None = field(default=None, repr=False, compare=False)


def element_functions_on_facets(mesh, facets: np.ndarray, intorder: int = 4):
    """The ten P2 functions of each facet's element at the facet's points.

    Returns the scikit-fem `FacetBasis`, the values (10, nf, nq), the reference
    gradients (10, 3, nf, nq) [1/m] and the P2 nodes (10, nf)."""
    import skfem as fem

    fb = fem.FacetBasis(mesh, fem.ElementTetP2(), facets=facets, intorder=intorder)
    values = np.stack([np.asarray(fb.basis[i][0]) for i in range(10)])
    grads = np.stack([fb.basis[i][0].grad for i in range(10)])
    return fb, values, grads, np.asarray(fb.element_dofs)


def facet_functions(values: np.ndarray, n_on: int = 6) -> np.ndarray:
    """Local indices, shape (n_on, nf), of the element functions that do not vanish on
    each facet, from their values (nb, nf, nq) at the facet's points."""
    size = np.abs(values).max(axis=2)  # (nb, nf)
    on = size > 1e-6 * size.max(axis=0)
    if not np.all(on.sum(axis=0) == n_on):
        raise ValueError(f"facet_functions: expected {n_on} functions not vanishing on every facet, "
                         f"got {sorted(set(on.sum(axis=0).tolist()))}")
    return np.argsort(~on, axis=0, kind="stable")[:n_on]


class MixedProblem:
    """The discretised inflation problem of a `TaggedMesh`.

    Parameters
    ----------
    tagged : TaggedMesh
        Tetrahedral mesh with material subdomains, a ``cavity`` boundary, optional
        ``clamp`` and symmetry planes.
    materials : dict[str, Gent or NeoHookean]
        Material per subdomain name; every element must belong to exactly one.
    intorder : int
        Tetrahedral quadrature order (positive weights: 2, 5, 6, 7).
    fused_kernels : bool
        Form the material tangent inside the compiled element kernel (numba) instead
        of storing it at every quadrature point, and the cavity terms in their compiled
        kernel (same results, faster, parallel over elements and facets).
    """

    def __init__(self, tagged, materials: dict, intorder: int = 2, fused_kernels: bool = True):
        import skfem as fem

        if intorder in (3, 4):
            raise ValueError("MixedProblem: `intorder` 3 and 4 have negative quadrature weights; use 2, 5, 6 or 7")
        mesh = tagged.mesh
        if not isinstance(mesh, fem.MeshTet1):
            raise ValueError(f"MixedProblem: the mesh must be a first-order tetrahedral mesh, got {type(mesh).__name__}")
        self.tagged = tagged
        self.mesh = mesh
        self.fused_kernels = fused_kernels
        names = list(materials)
        for name in names:
            tagged.subdomain(name)  # raises, listing the names present
        counts = np.zeros(mesh.nelements, dtype=int)
        for name in names:
            counts[np.asarray(tagged.subdomain(name))] += 1
        if not np.all(counts == 1):
            raise ValueError("MixedProblem: every element must belong to exactly one material subdomain "
                             f"({int(np.sum(counts == 0))} in none, {int(np.sum(counts > 1))} in several)")
        self.p2 = fem.CellBasis(mesh, fem.ElementTetP2(), intorder=intorder)
        self.n_nodes = self.p2.N
        self.X = self.p2.doflocs  # (3, n_nodes) [m]
        self.n_u = 3 * self.n_nodes
        self.length_scale = float(np.max(np.ptp(mesh.p, axis=1)))

        # pressure fields, one per material, on that material's vertices
        self.parts: list[_Part] = []
        offset = self.n_u
        for name in names:
            elems = np.asarray(tagged.subdomain(name), dtype=np.int64)
            bu = fem.CellBasis(mesh, fem.ElementTetP2(), intorder=intorder, elements=elems)
            bp = fem.CellBasis(mesh, fem.ElementTetP1(), intorder=intorder, elements=elems)
            verts = np.unique(mesh.t[:, elems])
            local = np.full(mesh.nvertices, -1)
            local[verts] = np.arange(verts.size)
            grads = np.stack([bu.basis[i][0].grad for i in range(10)])
            pvalues = np.stack([np.asarray(bp.basis[i][0]) for i in range(4)])
            nodes = bu.element_dofs
            udofs = (3 * nodes.T[:, :, None] + np.arange(3)).reshape(elems.size, 30)
            pdofs = offset + local[mesh.t[:, elems]].T
            inv_k = materials[name].inverse_bulk_modulus
            kpp = -inv_k * np.einsum("eq,aeq,beq->eab", bu.dx, pvalues, pvalues)
            iu4, ju4 = np.triu_indices(4)
            c = np.ascontiguousarray  # the compiled kernels want C order: copy once, not per call
            self.parts.append(_Part(name, materials[name], elems, c(grads), c(pvalues), c(bu.dx), c(nodes),
                                    udofs, pdofs, c(kpp[:, iu4, ju4])))
            offset += verts.size
        self.n_p = offset - self.n_u
        self.n_total = offset + 1
        self.pc_index = offset

        # cavity wall
        cav = np.asarray(tagged.boundary("cavity"), dtype=np.int64)
        fb, values, grads, nodes10 = element_functions_on_facets(mesh, cav)
        c = np.ascontiguousarray
        # only the facet's own six P2 functions: the other four of its element vanish on
        # the facet, and with them their tangential gradients, and cof(F) N needs only
        # tangential derivatives (Nanson), so they add nothing to V, g or H
        on = facet_functions(values)  # (6, nf)
        self.cav_values = c(np.take_along_axis(values, on[:, :, None], axis=0))
        self.cav_grads = c(np.take_along_axis(grads, on[:, None, :, None], axis=0))
        self.cav_nodes = c(np.take_along_axis(nodes10, on, axis=0))  # (6, nf)
        self.cav_udofs = (3 * self.cav_nodes.T[:, :, None] + np.arange(3)).reshape(cav.size, -1)  # (nf, 18)
        self.cav_X = c(np.asarray(fb.global_coordinates()))
        self.cav_normals = c(fb.normals)
        self.cav_dA = c(fb.dx)

        # constraints: clamp (all components) and symmetry rollers
        fixed = np.zeros(self.n_total, dtype=bool)
        if "clamp" in tagged.boundaries:
            nodes = self.p2.get_dofs(facets=np.asarray(tagged.boundaries["clamp"])).flatten()
            for c in range(3):
                fixed[3 * nodes + c] = True
        self.origin = np.zeros(3)
        self.symmetry_cuts_cavity = []
        cav_vertices = np.unique(mesh.facets[:, cav])
        for bname, comp in tagged.symmetry.items():
            facets = np.asarray(tagged.boundary(bname))
            nodes = self.p2.get_dofs(facets=facets).flatten()
            fixed[3 * nodes + comp] = True
            plane_vertices = np.unique(mesh.facets[:, facets])
            level = float(np.mean(mesh.p[comp, plane_vertices]))
            if np.ptp(mesh.p[comp, plane_vertices]) > 1e-9 * self.length_scale:
                raise ValueError(f"MixedProblem: symmetry boundary {bname!r} is not a plane of constant coordinate {comp}")
            self.origin[comp] = level
            if np.intersect1d(cav_vertices, plane_vertices).size:
                self.symmetry_cuts_cavity.append(bname)
        self.fixed = fixed
        self.free = np.flatnonzero(~fixed)
        self.n_free = self.free.size
        self.full_to_free = np.full(self.n_total, -1, dtype=np.int64)
        self.full_to_free[self.free] = np.arange(self.n_free)

        # sparsity pattern, upper triangle on the free unknowns
        iu30, ju30 = np.triu_indices(30)
        iu4, ju4 = np.triu_indices(4)
        self._iu30, self._ju30 = iu30, ju30
        self.cav_pairs = np.triu_indices(self.cav_udofs.shape[1])
        m = self.full_to_free
        blocks = []
        for part in self.parts:
            fu, fp = m[part.udofs], m[part.pdofs]
            blocks.append((fu[:, iu30], fu[:, ju30]))
            blocks.append((np.repeat(fu, 4, axis=1), np.tile(fp, (1, 30))))
            blocks.append((fp[:, iu4], fp[:, ju4]))
        cu = m[self.cav_udofs]
        blocks.append((cu[:, self.cav_pairs[0]], cu[:, self.cav_pairs[1]]))
        blocks.append((cu, np.full_like(cu, m[self.pc_index])))
        self.pattern = SparsityPattern(self.n_free, blocks)

    # ------------------------------------------------------------------ helpers
    def zero_state(self) -> np.ndarray:
        """The undeformed state: zero displacement and pressures; shape (n_total,)."""
        return np.zeros(self.n_total)

    def nodal_displacement(self, z: np.ndarray) -> np.ndarray:
        """Displacement of the P2 nodes [m], shape (n_nodes, 3)."""
        return z[:self.n_u].reshape(self.n_nodes, 3)

    def deformation_gradients(self, part: _Part, U: np.ndarray) -> np.ndarray:
        """F at the part's quadrature points, shape (3, 3, E, Q)."""
        Ue = U[part.nodes]  # (10, E, 3)
        F = np.einsum("nec,nJeq->cJeq", Ue, part.grads)
        for i in range(3):
            F[i, i] += 1.0
        return F

    def element_fields(self, z: np.ndarray) -> dict:
        """Per element at state ``z``, for ParaView: ``J``, the volume-weighted mean of
        det F over its quadrature points, and ``gent_fraction``, the largest
        ``(I1bar - 3)/Jm`` over them (0 in a part that is not Gent; the solver stops at
        0.98 of the lock). Arrays of shape (n_elements,)."""
        U = self.nodal_displacement(z)
        J = np.empty(self.mesh.nelements)
        lock = np.zeros(self.mesh.nelements)
        for part in self.parts:
            F = self.deformation_gradients(part, U)
            J[part.elements] = np.sum(determinant(F) * part.dx, axis=1) / np.sum(part.dx, axis=1)
            lock[part.elements] = gent_lock_fraction(part.material, F).max(axis=1)
        return {"J": J, "gent_fraction": lock}

    def _cavity_args(self, U: np.ndarray) -> tuple:
        """The arguments of the cavity kernels at nodal displacements ``U``."""
        Uf = np.transpose(U[self.cav_nodes], (0, 2, 1))
        return self.cav_values, self.cav_grads, Uf, self.cav_X, self.cav_normals, self.cav_dA, self.origin

    def cavity_volume(self, z: np.ndarray) -> float:
        """Cavity volume of the modelled part [m^3] at state ``z``."""
        return cavity_volume_terms(*self._cavity_args(self.nodal_displacement(z)), order=0)[0]

    # --------------------------------------------------------------- evaluation
    def evaluate(self, z: np.ndarray, target_volume: float, tangent: bool = True) -> Evaluation:
        """Residual (and tangent) of the bordered system at full state ``z``.

        Parameters
        ----------
        z : ndarray, shape (n_total,)
            Displacements [m], material pressures [Pa], cavity pressure [Pa].
        target_volume : float
            Prescribed cavity volume of the modelled part [m^3].
        tangent : bool
            Also assemble the matrix.
        """
        U = self.nodal_displacement(z)
        pc = z[self.pc_index]
        R = np.zeros(self.n_total)
        mats, points = [], []
        min_J, gent_frac, admissible = np.inf, 0.0, True
        energy = 0.0
        fused = HAVE_NUMBA and self.fused_kernels
        for part in self.parts:
            is_gent = isinstance(part.material, Gent)
            if fused:
                F, J, i1bar, p = kinematics(U, part.nodes, part.grads, z[part.pdofs], part.pvalues)
            else:
                F = self.deformation_gradients(part, U)
                J = determinant(F)
                i1bar = None  # computed once when the Gent check or the fused tangent needs it
            min_J = min(min_J, float(J.min()))
            if not np.all(J > 0):
                admissible = False
                break
            if is_gent:
                if i1bar is None:
                    i1bar = np.einsum("ij...,ij...->...", F, F) / np.cbrt(J) ** 2
                frac = float(np.max(i1bar - 3.0)) / part.material.locking_parameter
                gent_frac = max(gent_frac, frac)
                if not frac < 1.0:
                    admissible = False
                    break
            if fused:
                psi, d1, d2 = part.material.energy_derivatives(i1bar)
                ru, rp = mixed_residual(F, J, p, d1, part.dx, part.grads, part.pvalues,
                                        part.material.inverse_bulk_modulus)
            else:
                p = np.einsum("ea,aeq->eq", z[part.pdofs], part.pvalues)
                resp = point_response(part.material, F, p, tangent=tangent)
                ru = np.einsum("cJeq,nJeq->enc", resp.stress * part.dx, part.grads).reshape(-1, 30)
                rp = np.einsum("eq,aeq->ea", resp.constraint * part.dx, part.pvalues)
                psi = resp.energy
            inv_k = part.material.inverse_bulk_modulus
            energy += float(np.sum((psi + p * (J - 1.0) - (0.5 * inv_k) * p * p) * part.dx))
            R += np.bincount(part.udofs.ravel(), weights=ru.ravel(), minlength=self.n_total)
            R += np.bincount(part.pdofs.ravel(), weights=rp.ravel(), minlength=self.n_total)
            if fused and tangent:
                mats += self._material_blocks(part, F, p, d1, d2)
            elif fused:
                points.append((F, p, d1, d2))
            elif tangent:
                kuu = stiffness_uu(resp.tangent * part.dx, part.grads)
                kup = np.einsum("cJeq,nJeq,aeq->enca", resp.cof * part.dx, part.grads, part.pvalues,
                                optimize=True).reshape(-1, 30 * 4)
                mats += [kuu[:, self._iu30, self._ju30], kup, part.kpp_upper]
        if not admissible:
            return Evaluation(None, None, np.nan, False, min_J, gent_frac)
        cav = self._cavity_args(U)
        if fused:  # the load stiffness's upper entries times -p_c straight from the kernel
            V, g, Hu = cavity_terms(*cav, order=2 if tangent else 1, pairs=self.cav_pairs, scale=-pc)
        else:
            V, g, H = cavity_volume_terms(*cav, order=2 if tangent else 1)
            nd = self.cav_udofs.shape[1]
            Hu = -pc * H.reshape(-1, nd, nd)[:, self.cav_pairs[0], self.cav_pairs[1]] if tangent else None
        g = g.reshape(self.cav_udofs.shape)
        R -= pc * np.bincount(self.cav_udofs.ravel(), weights=g.ravel(), minlength=self.n_total)
        R[self.pc_index] = -(V - target_volume)
        matrix = None
        if tangent:
            mats += [Hu, -g]
            matrix = self.pattern.assemble(mats)
        energy -= pc * (V - target_volume)
        return Evaluation(R[self.free], matrix, V, True, min_J, gent_frac, energy,
                          points=points if fused and not tangent else None)

    def _material_blocks(self, part: _Part, F, p, d1, d2) -> list:
        kuu, kup = mixed_tangent(F, p, d1, d2, part.dx, part.grads, part.pvalues, self._iu30, self._ju30)
        return [kuu, kup.reshape(-1, 30 * 4), part.kpp_upper]

    def with_tangent(self, ev: Evaluation, z: np.ndarray, target_volume: float) -> Evaluation:
        """``ev`` (an admissible evaluation at state ``z``) with its matrix.

        From a residual-only evaluation with the compiled kernels, the matrix is formed
        from the point data that evaluation kept (F, p and the energy derivatives at
        every quadrature point): the same matrix as ``evaluate(z, target_volume)``'s,
        without the state's kinematics and residual again."""
        if ev.matrix is not None:
            return ev
        if ev.points is None:
            return self.evaluate(z, target_volume, tangent=True)
        mats = []
        for part, (F, p, d1, d2) in zip(self.parts, ev.points):
            mats += self._material_blocks(part, F, p, d1, d2)
        cav = self._cavity_args(self.nodal_displacement(z))
        _, g, Hu = cavity_terms(*cav, order=2, pairs=self.cav_pairs, scale=-z[self.pc_index])
        mats += [Hu, -g.reshape(self.cav_udofs.shape)]
        return replace(ev, matrix=self.pattern.assemble(mats), points=None)
