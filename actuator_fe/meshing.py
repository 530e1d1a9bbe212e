"""Tetrahedral meshes of the PneuNet actuator and of the verification shell (gmsh).

This is the only module that imports gmsh (lazily, inside the builders). Geometry is
built with OpenCASCADE in millimetres (its boolean tolerances suit that scale; scaling
the CAD model would turn its planes and spheres into B-splines), meshed in millimetres,
the mesh nodes then scaled to metres, at order 1 with first-order tetrahedra: the solver builds P2
fields on them (scikit-fem loses boundary tags on second-order gmsh meshes). Every
builder returns a `TaggedMesh` in SI units and, when given a path, writes the mesh as
a gmsh ``.msh`` (format 2.2, written by `actuator_fe.mesh_io.write_msh`) with a JSON
sidecar holding ``symmetry`` and ``meta``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from actuator_fe.interrupts import reinstall_handlers
from actuator_fe.mesh_io import MeshArrays, mirror_arrays, tagged_mesh_from_arrays, write_msh
from actuator_fe.mesh_presets import MeshParameterError, MeshPreset, get_preset
from actuator_fe.tagged_mesh import TaggedMesh

_MM = 1e-3  # metres per millimetre
_GMSH_TET, _GMSH_TRIANGLE, _GMSH_LINE = 4, 2, 1


class MeshingError(RuntimeError):
    """gmsh failed, or the mesh does not reproduce the geometry it was built from."""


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
    reinstall_handlers()  # gmsh resets SIGTERM to its default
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
    gmsh.option.setNumber("Mesh.OptimizeNetgen", 1)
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

    groups = [(dim, ptag, gmsh.model.getPhysicalName(dim, ptag),
               [int(e) for e in gmsh.model.getEntitiesForPhysicalGroup(dim, ptag)])
              for dim, ptag in gmsh.model.getPhysicalGroups()]
    # tetrahedra in the order of their volume entities (write_msh keeps this order)
    tets, entity_range, n_tets = [], {}, 0
    for e in sorted({e for dim, _, _, ents in groups if dim == 3 for e in ents}):
        t = elements(3, e, _GMSH_TET, 4)
        tets.append(t)
        entity_range[e] = np.arange(n_tets, n_tets + len(t))
        n_tets += len(t)
    volumes, surfaces, lines = {}, {}, {}
    for dim, _, name, entities in groups:
        if dim == 3:
            volumes[name] = np.concatenate([entity_range[e] for e in entities])
        elif dim == 2:
            surfaces[name] = np.concatenate([elements(2, e, _GMSH_TRIANGLE, 3) for e in entities])
        elif dim == 1:
            lines[name] = np.concatenate([elements(1, e, _GMSH_LINE, 2) for e in entities])
    if np.any(np.concatenate(tets) < 0):
        raise MeshingError("tetrahedra reference unknown nodes")
    return MeshArrays(points=points, tetrahedra=np.concatenate(tets), volumes=volumes,
                      surfaces=surfaces, lines=lines)


def _quality(gmsh) -> dict[str, float]:
    """Shape quality of the tetrahedra (gmsh's gamma: 1 regular, 0 flat)."""
    types, tags, _ = gmsh.model.mesh.getElements(3)
    tags = np.concatenate([tg for ty, tg in zip(types, tags) if ty == _GMSH_TET])
    q = np.asarray(gmsh.model.mesh.getElementQualities(tags, "gamma"))
    return {"quality_gamma_min": float(q.min()), "quality_gamma_p01": float(np.quantile(q, 0.01)),
            "quality_gamma_mean": float(q.mean())}


def _add_group(gmsh, dim: int, entities, name: str) -> None:
    entities = sorted(set(int(e) for e in entities))
    if not entities:
        raise MeshingError(f"no geometric entity found for the group {name!r}")
    gmsh.model.addPhysicalGroup(dim, entities, name=name)


# ---------------------------------------------------------------------------------
# Mesh measures (pure; used by the builders' self-checks and by tests)
# ---------------------------------------------------------------------------------

def signed_tet_volumes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volume of every tetrahedron [m^3] (positive for right-handed node order).

    ``points`` has shape (n_points, 3), ``tets`` (n_tets, 4) node indices.
    """
    x = points[tets]  # (n, 4, 3)
    a, b, c = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]
    return np.einsum("ni,ni->n", a, np.cross(b, c)) / 6.0


def element_volumes(mesh) -> np.ndarray:
    """Volume of every tetrahedron of a scikit-fem ``MeshTet`` [m^3], shape (n_elements,)."""
    return np.abs(signed_tet_volumes(mesh.p.T, mesh.t.T))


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
                "solid_volume_exact_m3": fraction * 4.0 / 3.0 * math.pi * (B**3 - A**3), **_quality(gmsh)}
        symmetry = {"symmetry_x": 0, "symmetry_y": 1, "symmetry_z": 2} if octant else {}
        tagged = tagged_mesh_from_arrays(arrays, symmetry=symmetry, meta=meta)
        tagged.meta["cavity_volume_mesh_m3"] = enclosed_volume(tagged, "cavity")
        tagged.meta["solid_volume_mesh_m3"] = subdomain_volume(tagged, "solid")
    if path is not None:
        write_msh(path, arrays, tagged)
    return tagged


# ---------------------------------------------------------------------------------
# The PneuNet actuator
# ---------------------------------------------------------------------------------

#: Relative tolerance of the meshed cavity and material volumes against the exact ones.
VOLUME_RTOL = 1e-9


def _add_box(occ, box, scale):
    lo = np.asarray(box.lo) * scale
    d = np.asarray(box.size) * scale
    return occ.addBox(*lo, *d)


def _box_field(gmsh, lo_mm, hi_mm, size_in, size_out):
    f = gmsh.model.mesh.field.add("Box")
    for key, value in zip(("XMin", "YMin", "ZMin"), lo_mm):
        gmsh.model.mesh.field.setNumber(f, key, float(value))
    for key, value in zip(("XMax", "YMax", "ZMax"), hi_mm):
        gmsh.model.mesh.field.setNumber(f, key, float(value))
    gmsh.model.mesh.field.setNumber(f, "VIn", float(size_in))
    gmsh.model.mesh.field.setNumber(f, "VOut", float(size_out))
    return f


def _bounding_box(gmsh, dim: int, tag: int) -> np.ndarray:
    """An entity's bounding box, rows (lo, hi) [mm], without gmsh's padding of 1e-7."""
    return np.array(gmsh.model.getBoundingBox(dim, tag)).reshape(2, 3) + np.array([[1e-7], [-1e-7]])


def _filleted_chambers(occ, cavity, geo, s: float) -> list:
    """``cavity`` (the half model's chamber boxes, then its channel boxes) with each
    chamber's ceiling edges filleted with ``geo.ceiling_fillet_m``, except the edge on
    the symmetry plane y = 0 (an interior line of the full chamber)."""
    n, zc, tol = geo.n_chambers, geo.chamber_ceiling_z_m * s, 1e-6
    out = []
    for dim, tag in cavity[:n]:
        lo_hi = np.array(occ.getBoundingBox(dim, tag)).reshape(2, 3)
        curves = []
        for _, c in occ.getEntitiesInBoundingBox(*(lo_hi[0] - tol), *(lo_hi[1] + tol), dim=1):
            box = np.array(occ.getBoundingBox(1, c)).reshape(2, 3)
            on_ceiling = np.all(np.abs(box[:, 2] - zc) < tol)
            on_symmetry = np.all(np.abs(box[:, 1]) < tol)
            if on_ceiling and not on_symmetry:
                curves.append(c)
        if len(curves) != 3:
            raise MeshingError(f"found {len(curves)} ceiling edges to fillet on chamber volume {tag}, not 3")
        out += occ.fillet([tag], curves, [geo.ceiling_fillet_m * s], removeVolume=True)
    if len(out) != n:
        raise MeshingError(f"filleting the chambers gave {len(out)} volumes, not {n}")
    return out + list(cavity[n:])


def _ceiling_edge_field(gmsh, cavity_faces, ceiling_z_mm: float, sizes: MeshPreset, s: float):
    """A size field growing linearly from ``ceiling_edge_size_m`` on the chambers'
    ceiling edges (the edges of the cavity faces in the plane z = 2t + h, where the top
    layer hinges on the walls) to the background size at ``ceiling_edge_distance_m``."""
    curves = {abs(c) for _, c in gmsh.model.getBoundary([(2, f) for f in cavity_faces], combined=False,
                                                       oriented=False)}
    on_ceiling = [c for c in sorted(curves) if np.all(np.abs(_bounding_box(gmsh, 1, c)[:, 2] - ceiling_z_mm) < 1e-6)]
    if not on_ceiling:
        raise MeshingError("found no cavity edges in the chamber ceiling plane")
    field = gmsh.model.mesh.field
    dist = field.add("Distance")
    field.setNumbers(dist, "CurvesList", on_ceiling)
    field.setNumber(dist, "Sampling", 200)
    thr = field.add("Threshold")
    field.setNumber(thr, "InField", dist)
    for key, value in (("SizeMin", sizes.ceiling_edge_size_m), ("SizeMax", sizes.size_m),
                       ("DistMin", 0.0), ("DistMax", sizes.ceiling_edge_distance_m)):
        field.setNumber(thr, key, value * s)
    return thr


def build_actuator_mesh(thickness_m: float, preset: str | MeshPreset = "coarse", half: bool = True,
                        path: str | Path | None = None, seed: int = 0, geometry=None) -> TaggedMesh:
    """Tetrahedral mesh of the PneuNet actuator for one top-layer thickness.

    Parameters
    ----------
    thickness_m : float
        Top-layer thickness t [m], in [1.5, 4.0] mm.
    preset : str or MeshPreset
        A name in `PRESETS` (``coarse``, ``library``, ``fine``, ``finer``) or sizes.
    half : bool
        True: the half model y >= 0 with the symmetry boundary ``symmetry`` (roller in
        y). False: the full model, the half mesh and its mirror image joined on y = 0
        (exactly symmetric, so it tests the symmetry condition and nothing else).
    path : str or Path, optional
        Also write the mesh there (``.msh`` plus a ``.json`` sidecar).
    seed : int
        gmsh's random seed.
    geometry : actuator_fe.geometry.ActuatorGeometry, optional
        The actuator's dimensions (default: ``ActuatorGeometry(thickness_m=thickness_m)``,
        SPEC.md's); a subclass overriding derived lengths meshes a variant of the
        design. Its thickness must equal ``thickness_m``.

    Returns
    -------
    TaggedMesh
        Subdomains ``ecoflex`` and ``elite``; boundaries ``cavity``, ``clamp`` (x = 0,
        both materials) and, for the half model, ``symmetry``; edge ``bottom_edge``
        (nodes of the line y = 0, z = 0, ordered by x). ``meta`` holds the geometry,
        the preset, and the exact and meshed volumes [m^3].

    Raises
    ------
    actuator_fe.geometry.GeometryError
        If the thickness is out of range or differs from ``geometry``'s.
    MeshingError
        If gmsh fails, the CAD cavity's volume differs from the exact one by more than
        `VOLUME_RTOL` (relative), or the meshed cavity or material volumes do (with
        ceiling fillets: lie outside the bounds of `_check_volume`).
    """
    from actuator_fe.geometry import ActuatorGeometry, GeometryError

    geo = ActuatorGeometry(thickness_m=thickness_m) if geometry is None else geometry
    if geo.thickness_m != thickness_m:
        raise GeometryError(f"build_actuator_mesh: geometry.thickness_m = {geo.thickness_m!r} "
                         f"differs from thickness_m = {thickness_m!r}")
    sizes = get_preset(preset)
    target = geo
    if sizes.reference_thickness_m is not None:  # mesh the reference, map it onto `target`
        geo = dataclasses.replace(geo, thickness_m=float(sizes.reference_thickness_m))
    s = 1.0 / _MM  # metres -> mm for the CAD model
    L, W2, H, zb = geo.length_m * s, geo.width_m / 2 * s, geo.height_m * s, geo.bottom_thickness_m * s
    with _gmsh_session("pneunet") as gmsh:
        occ = gmsh.model.occ
        # the half model y >= 0 (the full model is its mirror image, joined below)
        elite = _add_box(occ, geo.elite_box(half=True), s)
        eco = _add_box(occ, geo.ecoflex_box(half=True), s)
        cavity = [(3, _add_box(occ, b, s)) for b in geo.cavity_boxes(half=True)]
        if geo.ceiling_fillet_m > 0:
            cavity = _filleted_chambers(occ, cavity, geo, s)
        cavity, _ = occ.fuse(cavity[:1], cavity[1:])
        cad_volume = sum(occ.getMass(d, t) for d, t in cavity) / s**3
        if abs(cad_volume - geo.cavity_volume(half=True)) > VOLUME_RTOL * cad_volume:
            raise MeshingError(f"the CAD cavity's volume {cad_volume:.12e} m^3 differs from the exact "
                               f"{geo.cavity_volume(half=True):.12e} m^3")
        eco_cut, _ = occ.cut([(3, eco)], cavity)
        occ.fragment([(3, elite)] + eco_cut, [])  # conformal Elite/Ecoflex interface
        occ.synchronize()

        vols = [t for _, t in gmsh.model.getEntities(3)]
        elite_v = [v for v in vols if occ.getCenterOfMass(3, v)[2] < zb]
        eco_v = [v for v in vols if v not in elite_v]
        tol = 1e-6  # mm
        faces = {"cavity": [], "clamp": [], "symmetry": []}
        for _, f in gmsh.model.getBoundary([(3, v) for v in vols], combined=True, oriented=False):
            lo_hi = _bounding_box(gmsh, 2, abs(f))
            flat = np.abs(lo_hi[1] - lo_hi[0]) < tol
            at = lambda axis, value: flat[axis] and abs(lo_hi[0, axis] - value) < tol  # noqa: E731
            if at(0, 0.0):
                faces["clamp"].append(abs(f))
            elif at(1, 0.0):
                faces["symmetry"].append(abs(f))
            elif not (at(0, L) or at(1, W2) or at(2, 0.0) or at(2, H)):
                faces["cavity"].append(abs(f))
        bottom = []
        for _, c in gmsh.model.getEntities(1):
            lo_hi = np.array(gmsh.model.getBoundingBox(1, c)).reshape(2, 3)
            if np.all(np.abs(lo_hi[:, 1:]) < tol + 1e-7):
                bottom.append(c)
        _add_group(gmsh, 3, eco_v, "ecoflex")
        _add_group(gmsh, 3, elite_v, "elite")
        _add_group(gmsh, 2, faces["cavity"], "cavity")
        _add_group(gmsh, 2, faces["clamp"], "clamp")
        _add_group(gmsh, 2, faces["symmetry"], "symmetry")
        _add_group(gmsh, 1, bottom, "bottom_edge")

        # sizes: background, top layer, chamber region, channels (all in mm)
        h_top = min(sizes.top_layer_size_m, geo.thickness_m / sizes.top_layer_elements) * s
        fields = [
            _box_field(gmsh, (0, 0, zb + geo.chamber_height_m * s), (L, W2, H), h_top, sizes.size_m * s),
            _box_field(gmsh, (0, 0, zb), (L, W2, zb + geo.chamber_height_m * s),
                       sizes.chamber_region_size_m * s, sizes.size_m * s),
        ]
        pad = 0.5 * geo.channel_height_m * s
        for b in geo.channel_boxes(half=True):
            lo, hi = np.asarray(b.lo) * s - pad, np.asarray(b.hi) * s + pad
            fields.append(_box_field(gmsh, lo, hi, sizes.channel_size_m * s, sizes.size_m * s))
        if sizes.ceiling_edge_size_m is not None:
            fields.append(_ceiling_edge_field(gmsh, faces["cavity"], geo.chamber_ceiling_z_m * s, sizes, s))
        fmin = gmsh.model.mesh.field.add("Min")
        gmsh.model.mesh.field.setNumbers(fmin, "FieldsList", fields)
        gmsh.model.mesh.field.setAsBackgroundMesh(fmin)
        _set_uniform_size(gmsh, sizes.size_m * s, min_factor=0.0)
        _generate(gmsh, seed=seed)
        arrays = _model_arrays(gmsh)
        quality = _quality(gmsh)
        if target is not geo:
            arrays, distortion = _morphed(arrays, geo, target)
            quality = {**quality, **distortion}
            geo = target
        if not half:
            arrays = mirror_arrays(arrays, axis=1, plane_surfaces=("symmetry",), tol=1e-9 * geo.width_m)

        meta = {"kind": "actuator", "half": bool(half), "seed": int(seed),
                "preset": preset if isinstance(preset, str) else "custom",
                "preset_parameters": sizes.parameters(),
                "geometry": geo.describe(),
                "cavity_volume_exact_m3": geo.cavity_volume(half=half),
                "ecoflex_volume_exact_m3": geo.ecoflex_volume(half=half),
                "elite_volume_exact_m3": geo.elite_volume(half=half), **quality}
        tagged = tagged_mesh_from_arrays(arrays, symmetry={"symmetry": 1} if half else {}, meta=meta)
        tagged.meta["cavity_volume_mesh_m3"] = enclosed_volume(tagged, "cavity")
        for name in ("ecoflex", "elite"):
            tagged.meta[f"{name}_volume_mesh_m3"] = subdomain_volume(tagged, name)
        fillet = geo.fillet_volume(half=half)
        for name in ("cavity", "ecoflex", "elite"):
            exact, meshed = tagged.meta[f"{name}_volume_exact_m3"], tagged.meta[f"{name}_volume_mesh_m3"]
            _check_volume(name, meshed, exact, 0.0 if name == "elite" else fillet, -1 if name == "cavity" else 1)
        if fillet > 0:  # how much more of the cavity the facets across the fillets take
            tagged.meta["fillet_volume_exact_m3"] = fillet
            tagged.meta["fillet_volume_mesh_m3"] = fillet + (tagged.meta["cavity_volume_exact_m3"]
                                                             - tagged.meta["cavity_volume_mesh_m3"])
    if path is not None:
        write_msh(path, arrays, tagged)
    return tagged


#: Most extra volume the flat facets across a fillet may take, as a multiple of the
#: fillet's own: facets spanning a fillet in one piece make it a 45-degree chamfer, which
#: takes 1/2 r^2 per length against the fillet's (1 - pi/4) r^2, 2.33 times as much.
FILLET_FACET_RATIO = 1.4


def _check_volume(name: str, meshed: float, exact: float, fillet: float, side: int) -> None:
    """Raise `MeshingError` unless ``meshed`` is ``exact`` to `VOLUME_RTOL`, or, with
    fillets (``fillet`` > 0, their exact volume), off it only on the side ``side`` (-1:
    less, the cavity; +1: more, the Ecoflex around it), by up to `FILLET_FACET_RATIO`
    times ``fillet``: the facets on a fillet are chords of its arc."""
    slack = VOLUME_RTOL * exact
    low, high = exact - slack, exact + slack
    if side < 0:
        low -= FILLET_FACET_RATIO * fillet
    else:
        high += FILLET_FACET_RATIO * fillet
    if not low <= meshed <= high:
        raise MeshingError(f"meshed {name} volume {meshed:.12e} m^3 differs from the exact "
                           f"{exact:.12e} m^3 (relative {meshed / exact - 1:.2e})")


def _morphed(arrays: MeshArrays, source, target) -> tuple[MeshArrays, dict[str, float]]:
    """``arrays`` (a half model of ``source``) with its nodes mapped onto ``target``, and
    how the mapping distorts it (the range of the elements' volume ratios)."""
    from actuator_fe.geometry import morph_points

    points = morph_points(arrays.points, source, target)
    before = signed_tet_volumes(arrays.points, arrays.tetrahedra)
    after = signed_tet_volumes(points, arrays.tetrahedra)
    if np.any(np.sign(after) != np.sign(before)) or np.any(after == 0):
        raise MeshingError(f"mapping the t = {source.thickness_m / _MM:g} mm mesh onto "
                           f"t = {target.thickness_m / _MM:g} mm inverts elements")
    ratio = after / before
    return dataclasses.replace(arrays, points=points), {
        "morphed_from_thickness_m": float(source.thickness_m),
        "morph_volume_ratio_min": float(ratio.min()), "morph_volume_ratio_max": float(ratio.max())}


# ---------------------------------------------------------------------------------
# The committed meshes of meshes/ (read by the tests without gmsh)
# ---------------------------------------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class MeshSpec:
    """How one committed mesh is built: ``kind`` is ``actuator`` or ``shell``."""

    name: str
    kind: str
    params: dict

    def build(self, path: str | Path | None = None) -> TaggedMesh:
        """Build the mesh (and write it to ``path`` when given)."""
        if self.kind == "actuator":
            return build_actuator_mesh(path=path, **self.params)
        if self.kind == "shell":
            return build_shell_mesh(path=path, **self.params)
        raise MeshParameterError(f"kind must be 'actuator' or 'shell' (got {self.kind!r})")


def _actuator_spec(t_mm: float, half: bool, preset: str) -> MeshSpec:
    t_text = f"{t_mm:.3f}".rstrip("0")  # 4.0 -> "4.0", 2.95 -> "2.95"
    t_text += "0" if t_text.endswith(".") else ""
    name = f"actuator_t{t_text}_{'half' if half else 'full'}_{preset}"
    return MeshSpec(name=name, kind="actuator",
                    params={"thickness_m": t_mm * _MM, "preset": preset, "half": half})


def actuator_mesh(thickness_mm: float, preset: str = "coarse", half: bool = True) -> TaggedMesh:
    """The actuator's mesh: the committed one of ``meshes/`` when there is one for this
    thickness, preset and model (read without gmsh), otherwise meshed with gmsh."""
    from actuator_fe import mesh_io

    spec = _actuator_spec(thickness_mm, half, preset)
    if spec.name in mesh_io.committed_mesh_names():
        return mesh_io.load_committed_mesh(spec.name)
    return spec.build()


def _shell_spec(ratio: float, level: int) -> MeshSpec:
    A = 10.0 * _MM  # the closed form is scale-free; a radius of the actuator's scale
    B = ratio * A
    return MeshSpec(name=f"shell_octant_ratio{ratio:.1f}_level{level}", kind="shell",
                    params={"inner_radius_m": A, "outer_radius_m": B,
                            "size_m": (B - A) / 2**level, "octant": True})


#: The meshes committed in meshes/: coarse actuators (half models at the library's
#: end and middle thicknesses, one full model for the symmetry test) and thick-shell
#: octants at three sizes halving each time (B/A = 1.5 and 2, A = 10 mm).
COMMITTED_MESHES: tuple[MeshSpec, ...] = (
    _actuator_spec(1.5, True, "coarse"),
    _actuator_spec(2.9, True, "coarse"),
    _actuator_spec(4.0, True, "coarse"),
    _actuator_spec(4.0, False, "coarse"),
    *(_shell_spec(ratio, level) for ratio in (1.5, 2.0) for level in (1, 2, 3)),
)
