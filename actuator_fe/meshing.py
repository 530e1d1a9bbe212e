"""Tetrahedral meshes of the PneuNet actuator and of the verification shell (gmsh).

This is the only module that imports gmsh (lazily, inside the builders). Geometry is
built with OpenCASCADE in millimetres (its boolean tolerances suit that scale; scaling
the CAD model would turn its planes and spheres into B-splines), meshed in millimetres,
the mesh nodes then scaled to metres, at at order 1 with first-order tetrahedra: the solver builds P2
fields on them (scikit-fem loses boundary tags on second-order gmsh meshes). Every
builder returns a `TaggedMesh` in SI units and, when given a path, writes the mesh as
a gmsh ``.msh`` (format 4.1) with a JSON sidecar holding ``symmetry`` and ``meta``.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import numpy as np

from actuator_fe.mesh_io import MeshArrays, tagged_mesh_from_arrays, write_sidecar
from actuator_fe.tagged_mesh import TaggedMesh

_MM = 1e-3  # metres per millimetre
_GMSH_TET, _GMSH_TRIANGLE, _GMSH_LINE = 4, 2, 1


class MeshingError(RuntimeError):
    """gmsh failed, or the mesh does not reproduce the geometry it was built from."""


class MeshParameterError(ValueError):
    """A meshing parameter is out of range; the message names it."""


def _import_gmsh():
    try:
        import gmsh
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "meshing needs gmsh: pip install 'viscous-sequencing[fe]' (or pip install gmsh); "
            "the committed meshes in meshes/ load without it (actuator_fe.mesh_io)"
        ) from exc
    return gmsh


@contextlib.contextmanager
def _gmsh_session(name: str):
    """An initialised, quiet gmsh with one empty model; always finalised."""
    gmsh = _import_gmsh()
    if gmsh.isInitialized():
        raise MeshingError("gmsh is already initialised in this process (nested mesher call?)")
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.Verbosity", 2)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add(name)
        yield gmsh
    finally:
        gmsh.finalize()


def _set_uniform_size(gmsh, size_m: float, *, min_factor: float = 1.0) -> None:
    """Mesh size from the options only (no size from points, curvature or boundaries)."""
    gmsh.option.setNumber("Mesh.MeshSizeMin", min_factor * size_m)
    gmsh.option.setNumber("Mesh.MeshSizeMax", size_m)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)


def _generate(gmsh, *, seed: int = 0) -> None:
    gmsh.option.setNumber("Mesh.ElementOrder", 1)
    gmsh.option.setNumber("Mesh.RandomSeed", seed)
    gmsh.option.setNumber("Mesh.Optimize", 1)
    try:
        gmsh.model.mesh.generate(3)
        _scale_mesh_to_metres(gmsh)
    except Exception as exc:  # gmsh raises a bare Exception with its last error
        raise MeshingError(f"gmsh failed to mesh: {exc}") from exc


def _scale_mesh_to_metres(gmsh) -> None:
    """Scale the mesh nodes from mm to m (the CAD model stays in mm, exact)."""
    gmsh.model.mesh.affineTransform([_MM, 0, 0, 0, 0, _MM, 0, 0, 0, 0, _MM, 0])


def _model_arrays(gmsh) -> MeshArrays:
    """The current gmsh mesh as `MeshArrays`: only elements of named physical groups."""
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    points = np.asarray(coords, dtype=float).reshape(-1, 3)
    index = np.full(int(node_tags.max()) + 1, -1, dtype=np.int64)
    index[np.asarray(node_tags, dtype=np.int64)] = np.arange(len(node_tags))

    def elements(dim, entity, gtype, nper):
        types, _, enodes = gmsh.model.mesh.getElements(dim, entity)
        for t, nodes in zip(types, enodes):
            if t == gtype:
                return index[np.asarray(nodes, dtype=np.int64)].reshape(-1, nper)
        return np.zeros((0, nper), dtype=np.int64)

    tets, volumes, surfaces, lines = [], {}, {}, {}
    entity_range: dict[int, np.ndarray] = {}
    n_tets = 0
    for dim, ptag in gmsh.model.getPhysicalGroups():
        name = gmsh.model.getPhysicalName(dim, ptag)
        entities = gmsh.model.getEntitiesForPhysicalGroup(dim, ptag)
        if dim == 3:
            sel = []
            for e in entities:
                if e not in entity_range:
                    t = elements(3, e, _GMSH_TET, 4)
                    tets.append(t)
                    entity_range[e] = np.arange(n_tets, n_tets + len(t))
                    n_tets += len(t)
                sel.append(entity_range[e])
            volumes[name] = np.concatenate(sel)
        elif dim == 2:
            surfaces[name] = np.concatenate([elements(2, e, _GMSH_TRIANGLE, 3) for e in entities])
        elif dim == 1:
            lines[name] = np.unique(np.concatenate([elements(1, e, _GMSH_LINE, 2).ravel() for e in entities]))
    if np.any(np.concatenate(tets) < 0):
        raise MeshingError("tetrahedra reference unknown nodes")
    return MeshArrays(points=points, tetrahedra=np.concatenate(tets), volumes=volumes,
                      surfaces=surfaces, lines=lines)


def _write(gmsh, path: str | Path, tagged: TaggedMesh) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
    gmsh.option.setNumber("Mesh.Binary", 0)
    gmsh.option.setNumber("Mesh.SaveAll", 0)  # only elements of physical groups
    gmsh.write(str(path))
    write_sidecar(path, tagged)
    return path


def _add_group(gmsh, dim: int, entities, name: str) -> None:
    entities = sorted(set(int(e) for e in entities))
    if not entities:
        raise MeshingError(f"no geometric entity found for the group {name!r}")
    gmsh.model.addPhysicalGroup(dim, entities, name=name)


# ---------------------------------------------------------------------------------
# Mesh measures (pure; used by the builders' self-checks and by tests)
# ---------------------------------------------------------------------------------

def element_volumes(mesh) -> np.ndarray:
    """Volume of every tetrahedron of a scikit-fem ``MeshTet`` [m^3], shape (n_elements,)."""
    x = mesh.p[:, mesh.t]  # (3, 4, n)
    a, b, c = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]
    return np.abs(np.einsum("in,in->n", a, np.cross(b, c, axis=0))) / 6.0


def outward_facet_normals(mesh, facets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals pointing out of the solid, and areas, of boundary facets.

    Returns
    -------
    normals : ndarray, shape (3, k)
    areas : ndarray, shape (k,)  [m^2]
    """
    facets = np.asarray(facets)
    x = mesh.p[:, mesh.facets[:, facets]]  # (3, 3, k)
    n = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], axis=0)
    area2 = np.linalg.norm(n, axis=0)
    elem = mesh.f2t[0, facets]
    inward = mesh.p[:, mesh.t[:, elem]].mean(axis=1) - x.mean(axis=1)
    sign = np.where(np.einsum("in,in->n", n, inward) > 0, -1.0, 1.0)
    return n * sign / area2, area2 / 2.0


def enclosed_volume(tagged: TaggedMesh, boundary: str = "cavity") -> float:
    """Volume of the hole bounded by a named boundary, -(1/3) sum x . n_out A [m^3].

    Exact for flat facets. Symmetry planes through the origin contribute nothing, so a
    half or octant model gives the volume of its part of the hole.
    """
    mesh = tagged.mesh
    facets = tagged.boundary(boundary)
    normals, areas = outward_facet_normals(mesh, facets)
    centroids = mesh.p[:, mesh.facets[:, facets]].mean(axis=1)
    return float(-np.sum(np.einsum("in,in->n", centroids, normals) * areas) / 3.0)


def subdomain_volume(tagged: TaggedMesh, name: str) -> float:
    """Volume of a named material region [m^3]."""
    return float(element_volumes(tagged.mesh)[tagged.subdomain(name)].sum())


# ---------------------------------------------------------------------------------
# Thick spherical shell (verification case of SPEC.md section 4)
# ---------------------------------------------------------------------------------

def build_shell_mesh(inner_radius_m: float, outer_radius_m: float, size_m: float,
                     octant: bool = True, path: str | Path | None = None,
                     seed: int = 0) -> TaggedMesh:
    """Tetrahedral mesh of a thick spherical shell A <= |x| <= B centred at the origin.

    Parameters
    ----------
    inner_radius_m, outer_radius_m : float
        Reference radii A < B [m].
    size_m : float
        Target element edge length [m], uniform over the shell (no curvature or
        boundary-based grading), so that halving it refines the whole mesh evenly:
        use a geometric sequence (e.g. (B - A) / 2, / 4, / 8) for convergence studies.
    octant : bool
        True: the octant x, y, z >= 0 with the symmetry planes as boundaries
        ``symmetry_x`` (x = 0), ``symmetry_y``, ``symmetry_z``, each holding the
        displacement component normal to it. False: the full shell (no symmetry
        boundaries; rigid motions are then not constrained by the mesh).
    path : str or Path, optional
        Also write the mesh there (``.msh`` plus a ``.json`` sidecar).
    seed : int
        gmsh's random seed (the mesh is deterministic for a given seed).

    Returns
    -------
    TaggedMesh
        Subdomain ``solid``; boundaries ``cavity`` (r = A), ``outer`` (r = B) and the
        symmetry planes. ``meta`` holds the radii, the size, the exact and the meshed
        cavity volumes [m^3] (the facetted surface holds less than 4/3 pi A^3 / 8 for
        the octant: use the meshed value as the reference volume of the discrete model).
    """
    A, B, h = float(inner_radius_m), float(outer_radius_m), float(size_m)
    if not (A > 0 and B > A):
        raise MeshParameterError(f"radii must satisfy 0 < inner_radius_m < outer_radius_m (got {A}, {B})")
    if not (0 < h <= B - A):
        raise MeshParameterError(f"size_m must be in (0, outer - inner radius = {B - A}] (got {h})")
    with _gmsh_session("shell") as gmsh:
        occ = gmsh.model.occ
        a_mm, b_mm = A / _MM, B / _MM
        # the octant as a sphere patch (latitude 0..pi/2, azimuth 0..pi/2): no box
        # intersection, which OCC reports as hard to orient
        angles = (0.0, math.pi / 2, math.pi / 2) if octant else (-math.pi / 2, math.pi / 2, 2 * math.pi)
        outer = occ.addSphere(0, 0, 0, b_mm, -1, *angles)
        inner = occ.addSphere(0, 0, 0, a_mm, -1, *angles)
        occ.cut([(3, outer)], [(3, inner)])
        occ.synchronize()
        volumes = [t for d, t in gmsh.model.getEntities(3)]
        if len(volumes) != 1:
            raise MeshingError(f"expected one shell volume, got {len(volumes)}")
        groups: dict[str, list[int]] = {"cavity": [], "outer": [], "symmetry_x": [], "symmetry_y": [], "symmetry_z": []}
        for _, s in gmsh.model.getBoundary([(3, volumes[0])], oriented=False):
            if gmsh.model.getType(2, s) == "Plane":
                axis = int(np.argmin(np.abs(occ.getCenterOfMass(2, s))))
                groups["symmetry_" + "xyz"[axis]].append(s)
            else:  # a sphere patch: its radius from a point inside it
                lo, hi = gmsh.model.getParametrizationBounds(2, s)
                r = np.linalg.norm(gmsh.model.getValue(2, s, 0.5 * (np.asarray(lo) + np.asarray(hi))))
                groups["cavity" if abs(r - a_mm) < abs(r - b_mm) else "outer"].append(s)
        _add_group(gmsh, 3, volumes, "solid")
        for name, ents in groups.items():
            if octant or not name.startswith("symmetry"):
                _add_group(gmsh, 2, ents, name)
        _set_uniform_size(gmsh, h / _MM)
        _generate(gmsh, seed=seed)
        arrays = _model_arrays(gmsh)
        fraction = 0.125 if octant else 1.0
        meta = {"kind": "shell", "octant": bool(octant), "inner_radius_m": A, "outer_radius_m": B,
                "size_m": h, "seed": int(seed),
                "cavity_volume_exact_m3": fraction * 4.0 / 3.0 * math.pi * A**3,
                "solid_volume_exact_m3": fraction * 4.0 / 3.0 * math.pi * (B**3 - A**3)}
        symmetry = {"symmetry_x": 0, "symmetry_y": 1, "symmetry_z": 2} if octant else {}
        tagged = tagged_mesh_from_arrays(arrays, symmetry=symmetry, meta=meta)
        tagged.meta["cavity_volume_mesh_m3"] = enclosed_volume(tagged, "cavity")
        tagged.meta["solid_volume_mesh_m3"] = subdomain_volume(tagged, "solid")
        if path is not None:
            _write(gmsh, path, tagged)
    return tagged
