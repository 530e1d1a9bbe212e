"""Tetrahedral meshes with named regions: from arrays or ``.msh`` files to `TaggedMesh`.

The mesher (`actuator_fe.meshing`, the only module importing gmsh) and the ``.msh``
reader below both produce a `MeshArrays` (points, tetrahedra and named groups of
tetrahedra, triangles and line nodes); `tagged_mesh_from_arrays` turns it into the
`TaggedMesh` the solver reads. Nodes that no tetrahedron uses (gmsh leaves some, e.g.
the nodes of geometric points) are dropped and the numbering compacted, so the node
columns of the scikit-fem mesh are the surviving points in their original order.

Reading needs meshio and scikit-fem, not gmsh: the committed meshes in ``meshes/``
load with `load_committed_mesh` on a machine without the mesher.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from actuator_fe.atomic import atomic_output, write_text_atomic

from actuator_fe.tagged_mesh import TaggedMesh

#: The folder of the committed meshes (``meshes/`` at the repository root).
COMMITTED_MESH_DIR = Path(__file__).resolve().parent.parent / "meshes"

_MESHIO_DIM = {"tetra": 3, "triangle": 2, "line": 1}


class MeshFormatError(ValueError):
    """A mesh file or array set is inconsistent (e.g. a boundary triangle that is no facet)."""


@dataclass(frozen=True, kw_only=True)
class MeshArrays:
    """A first-order tetrahedral mesh with named groups, before conversion to scikit-fem.

    Attributes
    ----------
    points : ndarray, shape (n_points, 3)
        Node coordinates [m].
    tetrahedra : ndarray of int, shape (n_tets, 4)
        Node indices (into ``points``) of every tetrahedron.
    volumes : dict[str, ndarray of int]
        Group name -> indices (into ``tetrahedra``) of its tetrahedra.
    surfaces : dict[str, ndarray of int, shape (k, 3)]
        Group name -> node triples of its triangles.
    lines : dict[str, ndarray of int, shape (k, 2)]
        Group name -> node pairs of its line segments.
    """

    points: np.ndarray
    tetrahedra: np.ndarray
    volumes: dict[str, np.ndarray]
    surfaces: dict[str, np.ndarray]
    lines: dict[str, np.ndarray] = field(default_factory=dict)


def facet_indices(mesh, triangles: np.ndarray) -> np.ndarray:
    """Indices of the scikit-fem facets of ``mesh`` matching the given triangles.

    Parameters
    ----------
    mesh : skfem.MeshTet
    triangles : ndarray of int, shape (k, 3)
        Node triples (any orientation).

    Returns
    -------
    ndarray of int, shape (k,)
        Facet indices into ``mesh.facets``, in the order of ``triangles``.

    Raises
    ------
    MeshFormatError
        If a triangle is not a facet of the mesh.
    """
    n = np.int64(mesh.p.shape[1])

    def key(tri):  # an integer per sorted node triple; n**3 < 2**63 for n < 2e6
        s = np.sort(np.asarray(tri, dtype=np.int64), axis=0)
        return (s[0] * n + s[1]) * n + s[2]

    facet_keys = key(mesh.facets)
    order = np.argsort(facet_keys)
    wanted = key(np.asarray(triangles).T)
    pos = np.searchsorted(facet_keys, wanted, sorter=order)
    pos = np.minimum(pos, len(order) - 1)
    found = order[pos]
    if not np.array_equal(facet_keys[found], wanted):
        missing = int(np.count_nonzero(facet_keys[found] != wanted))
        raise MeshFormatError(f"{missing} boundary triangles are not facets of the tetrahedral mesh")
    return found


def tagged_mesh_from_arrays(arrays: MeshArrays, *, symmetry: dict[str, int] | None = None,
                            meta: dict[str, Any] | None = None,
                            edge_sort_axis: int = 0) -> TaggedMesh:
    """Build the `TaggedMesh` (scikit-fem ``MeshTet``) from named mesh arrays.

    Parameters
    ----------
    arrays : MeshArrays
        Points [m], tetrahedra and named groups.
    symmetry : dict[str, int], optional
        Boundary name -> displacement component held at zero on it.
    meta : dict, optional
        Description stored in ``TaggedMesh.meta``.
    edge_sort_axis : int
        Coordinate along which the nodes of every named line are ordered (0: x).

    Returns
    -------
    TaggedMesh
        With the scikit-fem mesh's own ``boundaries``/``subdomains`` set to the same
        named index sets.
    """
    from skfem import MeshTet

    tets = np.asarray(arrays.tetrahedra, dtype=np.int64)
    used = np.unique(tets)
    new_index = np.full(len(arrays.points), -1, dtype=np.int64)
    new_index[used] = np.arange(len(used))

    def renumber(idx, what):
        out = new_index[np.asarray(idx, dtype=np.int64)]
        if np.any(out < 0):
            raise MeshFormatError(f"{what} uses nodes that belong to no tetrahedron")
        return out

    points = np.asarray(arrays.points, dtype=float)[used]
    mesh = MeshTet(np.ascontiguousarray(points.T), np.ascontiguousarray(renumber(tets, "tetrahedra").T))
    subdomains = {name: np.asarray(idx, dtype=np.int64) for name, idx in arrays.volumes.items()}
    boundaries = {name: facet_indices(mesh, renumber(tri, f"surface {name!r}"))
                  for name, tri in arrays.surfaces.items()}
    edges = {}
    for name, segments in arrays.lines.items():
        nodes = np.unique(renumber(segments, f"line {name!r}"))
        edges[name] = nodes[np.argsort(mesh.p[edge_sort_axis, nodes], kind="stable")]
    mesh = dataclasses.replace(mesh, _boundaries=boundaries, _subdomains=subdomains)
    meta = dict(meta or {})
    meta.setdefault("n_nodes", int(mesh.p.shape[1]))
    meta.setdefault("n_elements", int(mesh.t.shape[1]))
    meta.setdefault("n_unused_nodes_dropped", int(len(arrays.points) - len(used)))
    return TaggedMesh(mesh=mesh, subdomains=subdomains, boundaries=boundaries, edges=edges,
                      symmetry=dict(symmetry or {}), meta=meta)


def read_msh_arrays(path: str | Path) -> MeshArrays:
    """Read a first-order gmsh ``.msh`` file with named physical groups (via meshio).

    Tetrahedra are kept in file order; physical volumes, surfaces and curves become
    `MeshArrays` groups by their names. Points keep meshio's numbering.
    """
    import meshio.gmsh

    try:  # gmsh's reader itself: meshio.read prints its own message and calls sys.exit on failure
        m = meshio.gmsh.read(str(path))
    except meshio.ReadError as exc:
        raise MeshFormatError(f"{path} is not a gmsh mesh meshio can read" + (f": {exc}" if str(exc) else "")) from None
    names = {(int(tag), int(dim)): name for name, (tag, dim) in
             ((n, v[:2]) for n, v in m.field_data.items())}
    if "gmsh:physical" not in m.cell_data:
        raise MeshFormatError(f"{path}: no physical groups")
    tets, volumes, surfaces, lines = [], {}, {}, {}
    n_tets = 0
    for block, phys in zip(m.cells, m.cell_data["gmsh:physical"]):
        dim = _MESHIO_DIM.get(block.type)
        if dim is None:
            if block.type in ("vertex",):
                continue
            raise MeshFormatError(f"{path}: cell type {block.type!r} not supported (mesh at order 1)")
        phys = np.asarray(phys, dtype=np.int64)
        data = np.asarray(block.data, dtype=np.int64)
        if dim == 3:
            tets.append(data)
        for tag in np.unique(phys):
            name = names.get((int(tag), dim), f"{dim}d_{tag}")
            sel = np.flatnonzero(phys == tag)
            if dim == 3:
                volumes[name] = np.concatenate([volumes.get(name, np.zeros(0, np.int64)), n_tets + sel])
            elif dim == 2:
                surfaces[name] = np.concatenate([surfaces.get(name, np.zeros((0, 3), np.int64)), data[sel]])
            else:
                lines[name] = np.concatenate([lines.get(name, np.zeros((0, 2), np.int64)), data[sel]])
        if dim == 3:
            n_tets += len(data)
    if not tets:
        raise MeshFormatError(f"{path}: no tetrahedra")
    return MeshArrays(points=np.asarray(m.points, dtype=float), tetrahedra=np.concatenate(tets),
                      volumes=volumes, surfaces=surfaces, lines=lines)


def mirror_arrays(arrays: MeshArrays, *, axis: int = 1, plane_surfaces: tuple[str, ...] = ("symmetry",),
                  tol: float = 1e-12) -> MeshArrays:
    """The mesh and its mirror image in the plane ``x[axis] = 0``, joined on the plane.

    Nodes on the plane (``|x[axis]| <= tol`` [m]) are shared, so the result is conformal
    and exactly symmetric; the surfaces named in ``plane_surfaces`` become interior and
    are dropped; every other group is doubled (a line on the plane stays itself).
    Mirrored tetrahedra are renumbered to keep their orientation.

    Returns
    -------
    MeshArrays
        Points: the original ones, then the mirror images of those off the plane.
        Tetrahedra: the original ones, then their images (volume group indices too).
    """
    pts = np.asarray(arrays.points, dtype=float)
    off = np.flatnonzero(np.abs(pts[:, axis]) > tol)
    image = np.arange(len(pts))
    image[off] = len(pts) + np.arange(len(off))
    mirrored = pts[off].copy()
    mirrored[:, axis] *= -1
    tets = np.asarray(arrays.tetrahedra)
    n_tets = len(tets)
    tets_image = image[tets][:, [1, 0, 2, 3]]  # a reflection flips the orientation
    surfaces = {name: np.concatenate([tri, image[tri][:, [1, 0, 2]]])
                for name, tri in arrays.surfaces.items() if name not in plane_surfaces}
    lines = {}
    for name, seg in arrays.lines.items():
        both = np.sort(np.concatenate([seg, image[seg]]), axis=1)
        lines[name] = np.unique(both, axis=0)
    return MeshArrays(points=np.vstack([pts, mirrored]), tetrahedra=np.vstack([tets, tets_image]),
                      volumes={name: np.concatenate([idx, n_tets + np.asarray(idx)])
                               for name, idx in arrays.volumes.items()},
                      surfaces=surfaces, lines=lines)


def write_msh(path: str | Path, arrays: MeshArrays, tagged: TaggedMesh | None = None) -> Path:
    """Write named mesh arrays as a gmsh ``.msh`` (format 2.2, ASCII) via meshio.

    Physical groups carry the names; tetrahedra keep their order (one block, so
    `read_msh` gives back the same element numbering). With ``tagged``, its
    ``symmetry`` and ``meta`` go to the JSON sidecar ``<name>.json``.
    """
    import meshio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    field_data, tag = {}, 0
    n_tets = len(arrays.tetrahedra)
    tet_tags = np.zeros(n_tets, dtype=np.int64)
    for name, idx in arrays.volumes.items():
        tag += 1
        field_data[name] = np.array([tag, 3])
        if np.any(tet_tags[idx]):
            raise MeshFormatError(f"volume groups overlap (group {name!r})")
        tet_tags[idx] = tag
    if np.any(tet_tags == 0):
        raise MeshFormatError("some tetrahedra belong to no volume group")
    cells, tags = [("tetra", np.asarray(arrays.tetrahedra))], [tet_tags]
    for kind, groups, dim in (("triangle", arrays.surfaces, 2), ("line", arrays.lines, 1)):
        for name, conn in groups.items():
            tag += 1
            field_data[name] = np.array([tag, dim])
            cells.append((kind, np.asarray(conn)))
            tags.append(np.full(len(conn), tag, dtype=np.int64))
    mesh = meshio.Mesh(np.asarray(arrays.points, dtype=float), cells,
                       cell_data={"gmsh:physical": tags, "gmsh:geometrical": tags},
                       field_data=field_data)
    with atomic_output(path) as tmp:  # never a half-written mesh
        meshio.write(str(tmp), mesh, file_format="gmsh22", binary=False, float_fmt=".16g")
    if tagged is not None:
        write_sidecar(path, tagged)
    return path


def _sidecar(path: Path) -> Path:
    return path.with_suffix(".json")


def read_msh(path: str | Path) -> TaggedMesh:
    """Load a ``.msh`` file written by `actuator_fe.meshing` into a `TaggedMesh`.

    A sidecar ``<name>.json`` next to the file, when present, gives ``symmetry`` and
    ``meta`` (geometry, preset, exact volumes); without it the symmetry table is empty.
    Coordinates are read as stored (SI, metres, for the meshes of this package).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file {path} does not exist")
    arrays = read_msh_arrays(path)
    info = {}
    if _sidecar(path).is_file():
        info = json.loads(_sidecar(path).read_text())
        if not (isinstance(info, dict) and isinstance(info.get("meta", {}), dict)
                and isinstance(info.get("symmetry", {}), dict)):
            raise MeshFormatError(f"{_sidecar(path)} is not a mesh sidecar (an object with "
                                  "'symmetry' and 'meta' objects)")
    meta = dict(info.get("meta", {}))
    meta["source"] = str(path)
    return tagged_mesh_from_arrays(arrays, symmetry=info.get("symmetry", {}), meta=meta)


def write_sidecar(path: str | Path, tagged: TaggedMesh) -> Path:
    """Write the ``symmetry`` table and the JSON-serialisable ``meta`` next to a ``.msh``."""
    path = _sidecar(Path(path))
    meta = {k: v for k, v in tagged.meta.items() if k != "source" and _is_json(v)}
    write_text_atomic(path, json.dumps({"symmetry": tagged.symmetry, "meta": meta}, indent=1, sort_keys=True) + "\n")
    return path


def _is_json(value) -> bool:
    try:
        json.dumps(value)
    except TypeError:
        return False
    return True


def committed_mesh_names() -> list[str]:
    """Names of the meshes in ``meshes/`` (file stems), sorted."""
    return sorted(p.stem for p in COMMITTED_MESH_DIR.glob("*.msh"))


def load_committed_mesh(name: str) -> TaggedMesh:
    """Load one of the committed meshes of ``meshes/`` by name, without gmsh.

    Parameters
    ----------
    name : str
        File stem, e.g. ``actuator_t4.0_half_coarse`` or ``shell_octant_b1.5_h0``;
        see `committed_mesh_names`.

    Raises
    ------
    FileNotFoundError
        With the list of names present.
    """
    path = COMMITTED_MESH_DIR / f"{name}.msh"
    if not path.is_file():
        present = ", ".join(committed_mesh_names()) or "none"
        raise FileNotFoundError(f"no committed mesh named {name!r} in {COMMITTED_MESH_DIR} (present: {present})")
    return read_msh(path)
