"""Meshes of the actuator and the verification shell: named regions, exact volumes,
the committed meshes of meshes/, the .msh round trip and the `meshes` command."""

import dataclasses

import numpy as np
import pytest

from actuator_fe.geometry import ActuatorGeometry, GeometryError
from actuator_fe.mesh_io import (MeshArrays, committed_mesh_names, load_committed_mesh, read_msh,
                                 tagged_mesh_from_arrays)
from actuator_fe.mesh_presets import PRESETS
from actuator_fe.meshing import (COMMITTED_MESHES, FILLET_FACET_RATIO, enclosed_volume, outward_facet_normals,
                                 subdomain_volume)
from actuator_fe.tagged_mesh import MissingRegionError

MM = 1e-3


def _facet_points(tagged, name):
    m = tagged.mesh
    return m.p[:, m.facets[:, tagged.boundary(name)]]  # (3, 3, k)


def check_actuator(tagged, t_mm, half, geometry=None):
    """Every property of an actuator mesh that does not depend on the mesher (of SPEC.md's
    geometry, or of ``geometry``)."""
    g = geometry or ActuatorGeometry(thickness_m=t_mm * MM)
    m = tagged.mesh
    assert set(tagged.subdomains) == {"ecoflex", "elite"}
    assert set(tagged.boundaries) == ({"cavity", "clamp", "symmetry"} if half else {"cavity", "clamp"})
    assert tagged.symmetry == ({"symmetry": 1} if half else {})
    # exact volumes (the geometry is all planes), or, with fillets, the facets' chords
    # across them take up to FILLET_FACET_RATIO times the fillets' volume and area more
    fillet_area = g.n_chambers * 2 * (1 - np.pi / 4) * g.ceiling_fillet_m**2  # in the plane y = 0
    dv = FILLET_FACET_RATIO * g.fillet_volume(half=half)
    da = FILLET_FACET_RATIO * fillet_area
    assert enclosed_volume(tagged) == pytest.approx(g.cavity_volume(half=half) - dv / 2, rel=1e-9, abs=dv / 2)
    assert subdomain_volume(tagged, "ecoflex") == pytest.approx(g.ecoflex_volume(half=half) + dv / 2,
                                                                rel=1e-9, abs=dv / 2)
    assert subdomain_volume(tagged, "elite") == pytest.approx(g.elite_volume(half=half), rel=1e-9)
    # materials: Elite below z = 2t, Ecoflex above
    zc = m.p[2, m.t].mean(axis=0)
    assert np.all(zc[tagged.subdomain("elite")] < g.bottom_thickness_m)
    assert np.all(zc[tagged.subdomain("ecoflex")] > g.bottom_thickness_m)
    assert len(tagged.subdomain("elite")) + len(tagged.subdomain("ecoflex")) == m.t.shape[1]
    # the clamp is the whole end face x = 0, both materials
    clamp = _facet_points(tagged, "clamp")
    assert np.abs(clamp[0]).max() < 1e-15
    assert np.sum(outward_facet_normals(m, tagged.boundary("clamp"))[1]) == pytest.approx(
        g.outer_box(half).size[1] * g.height_m, rel=1e-9)
    clamp_elems = m.f2t[0, tagged.boundary("clamp")]
    assert np.intersect1d(clamp_elems, tagged.subdomain("elite")).size
    assert np.intersect1d(clamp_elems, tagged.subdomain("ecoflex")).size
    if half:
        assert np.abs(_facet_points(tagged, "symmetry")[1]).max() < 1e-15
        cut = sum(b.size[0] * b.size[2] for b in g.cavity_boxes(half)) - fillet_area
        assert np.sum(outward_facet_normals(m, tagged.boundary("symmetry"))[1]) == pytest.approx(
            g.length_m * g.height_m - cut + da / 2, rel=1e-9, abs=da / 2)
    # the cavity is closed: inside the outer box, off its faces; all facets on boundaries
    cav = _facet_points(tagged, "cavity").mean(axis=1)
    assert cav[0].min() > g.wall_thickness_m and cav[0].max() < g.length_m - g.wall_thickness_m
    assert cav[2].min() >= g.bottom_thickness_m - 1e-15 and cav[2].max() <= g.chamber_ceiling_z_m + 1e-15
    assert np.isin(tagged.boundary("cavity"), m.boundary_facets()).all()
    # bottom edge: on y = z = 0, ordered by x, from the clamp to the tip
    e = tagged.edge("bottom_edge")
    assert np.abs(m.p[1:, e]).max() < 1e-15
    assert np.all(np.diff(m.p[0, e]) > 0)
    assert m.p[0, e[0]] == 0.0 and m.p[0, e[-1]] == pytest.approx(g.length_m)
    # the skfem mesh carries the same names
    assert set(m.boundaries) == set(tagged.boundaries) and set(m.subdomains) == set(tagged.subdomains)


# --- committed meshes (no gmsh needed) ------------------------------------------------

def test_committed_meshes_are_all_present():
    assert committed_mesh_names() == sorted(spec.name for spec in COMMITTED_MESHES)


def test_actuator_mesh_reads_the_committed_one_and_meshes_the_others(monkeypatch):
    from actuator_fe import meshing
    from actuator_fe.mesh_io import load_committed_mesh

    m = meshing.actuator_mesh(4.0, "coarse", half=False)
    ref = load_committed_mesh("actuator_t4.0_full_coarse")
    assert np.array_equal(m.mesh.p, ref.mesh.p) and np.array_equal(m.mesh.t, ref.mesh.t)
    built = []
    monkeypatch.setattr(meshing.MeshSpec, "build", lambda self, path=None: built.append(self.params))
    meshing.actuator_mesh(2.95, "coarse")  # no committed mesh: gmsh (stubbed here)
    assert built == [{"thickness_m": pytest.approx(2.95e-3), "preset": "coarse", "half": True}]


@pytest.mark.parametrize("name,t_mm,half", [("actuator_t1.5_half_coarse", 1.5, True),
                                            ("actuator_t2.9_half_coarse", 2.9, True),
                                            ("actuator_t4.0_half_coarse", 4.0, True),
                                            ("actuator_t4.0_full_coarse", 4.0, False)])
def test_committed_actuator_meshes(name, t_mm, half):
    tagged = load_committed_mesh(name)
    check_actuator(tagged, t_mm, half)
    # built with today's coarse preset (regenerate with `make meshes` after changing it)
    assert tagged.meta["preset_parameters"] == pytest.approx(PRESETS["coarse"].parameters())


@pytest.mark.parametrize("ratio", [1.5, 2.0])
def test_committed_shell_meshes_converge_to_the_sphere(ratio):
    errors = []
    for level in (1, 2, 3):
        tagged = load_committed_mesh(f"shell_octant_ratio{ratio:.1f}_level{level}")
        m, A, B = tagged.mesh, tagged.meta["inner_radius_m"], tagged.meta["outer_radius_m"]
        assert B / A == pytest.approx(ratio)
        assert tagged.symmetry == {"symmetry_x": 0, "symmetry_y": 1, "symmetry_z": 2}
        for name, axis in tagged.symmetry.items():
            assert np.abs(_facet_points(tagged, name)[axis]).max() < 1e-15
        np.testing.assert_allclose(np.linalg.norm(_facet_points(tagged, "cavity"), axis=0), A, rtol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(_facet_points(tagged, "outer"), axis=0), B, rtol=1e-12)
        covered = np.concatenate([tagged.boundary(n) for n in tagged.boundaries])
        assert np.array_equal(np.sort(covered), np.sort(m.boundary_facets()))
        v = enclosed_volume(tagged)
        assert v == pytest.approx(tagged.meta["cavity_volume_mesh_m3"], rel=1e-12)
        errors.append(1 - v / tagged.meta["cavity_volume_exact_m3"])
    # inscribed facets: the volume error is positive and falls like size^2
    assert all(e > 0 for e in errors)
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((rates > 1.5) & (rates < 2.5)), rates


def test_missing_committed_mesh_lists_the_names_present():
    with pytest.raises(FileNotFoundError, match="actuator_t4.0_half_coarse"):
        load_committed_mesh("no_such_mesh")


def test_missing_region_is_an_error_listing_names():
    tagged = load_committed_mesh("actuator_t4.0_half_coarse")
    with pytest.raises(MissingRegionError, match="cavity, clamp, symmetry"):
        tagged.boundary("outlet")


def test_unused_nodes_are_dropped_and_groups_renumbered():
    tagged = load_committed_mesh("shell_octant_ratio2.0_level1")
    m = tagged.mesh
    # prepend two stray points: every index shifts by 2
    pts = np.vstack([[[9.0, 9.0, 9.0], [8.0, 8.0, 8.0]], m.p.T])
    tri = {n: m.facets[:, tagged.boundary(n)].T + 2 for n in tagged.boundaries}
    arrays = MeshArrays(points=pts, tetrahedra=m.t.T + 2, volumes={"solid": np.arange(m.t.shape[1])},
                        surfaces=tri, lines={"a_line": np.array([5, 3])})
    again = tagged_mesh_from_arrays(arrays)
    np.testing.assert_array_equal(again.mesh.p, m.p)
    assert again.meta["n_unused_nodes_dropped"] == 2
    for n in tagged.boundaries:
        np.testing.assert_array_equal(again.boundary(n), tagged.boundary(n))
    np.testing.assert_array_equal(np.sort(again.edge("a_line")), [1, 3])


# --- the mesher (gmsh) -----------------------------------------------------------------

@pytest.fixture(scope="module")
def meshing():
    pytest.importorskip("gmsh")
    import actuator_fe.meshing as meshing
    return meshing


@pytest.mark.parametrize("t_mm", [1.5, 2.2, 3.3, 4.0])
def test_built_actuator_mesh_is_exact_and_named(meshing, t_mm):
    tagged = meshing.build_actuator_mesh(t_mm * MM, "coarse")
    check_actuator(tagged, t_mm, half=True)
    assert tagged.meta["cavity_volume_mesh_m3"] == pytest.approx(tagged.meta["cavity_volume_exact_m3"], rel=1e-9)
    assert tagged.meta["quality_gamma_min"] > 0.02


def test_full_model_is_twice_the_half_model(meshing, tmp_path):
    full = meshing.build_actuator_mesh(4.0 * MM, "coarse", half=False, path=tmp_path / "full.msh")
    half = load_committed_mesh("actuator_t4.0_half_coarse")
    check_actuator(full, 4.0, half=False)
    assert enclosed_volume(full) / enclosed_volume(half) == pytest.approx(2.0, rel=1e-9)
    for name in ("ecoflex", "elite"):
        assert subdomain_volume(full, name) / subdomain_volume(half, name) == pytest.approx(2.0, rel=1e-9)
    # the bottom edge of the full model is the line y = 0 inside the bottom face
    e = full.edge("bottom_edge")
    assert np.abs(full.mesh.p[1, e]).max() < 1e-15 and len(e) > 5


def test_a_variant_geometry_is_meshed_as_given(meshing):
    """A geometry subclass (here thinner walls) is meshed with its own dimensions, and
    the builder's exact-volume check uses them."""
    from actuator_fe.geometry import ActuatorGeometry

    class ThinWalls(ActuatorGeometry):
        @property
        def wall_thickness_m(self):
            return self.thickness_m

    geo = ThinWalls(thickness_m=4.0 * MM)
    tagged = meshing.build_actuator_mesh(geo.thickness_m, "coarse", geometry=geo)
    spec = ActuatorGeometry(thickness_m=4.0 * MM)
    assert np.ptp(tagged.mesh.p[1]) == pytest.approx(geo.width_m / 2, rel=1e-12)
    assert geo.width_m < spec.width_m and geo.cavity_volume() > spec.cavity_volume()
    assert tagged.meta["cavity_volume_mesh_m3"] == pytest.approx(geo.cavity_volume(half=True), rel=1e-9)
    with pytest.raises(GeometryError, match="differs"):
        meshing.build_actuator_mesh(3.0 * MM, "coarse", geometry=geo)


def test_msh_round_trip(meshing, tmp_path):
    path = tmp_path / "a.msh"
    built = meshing.build_actuator_mesh(2.9 * MM, "coarse", path=path)
    read = read_msh(path)
    np.testing.assert_allclose(read.mesh.p, built.mesh.p, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(read.mesh.t, built.mesh.t)
    for table in ("subdomains", "boundaries", "edges"):
        a, b = getattr(built, table), getattr(read, table)
        assert set(a) == set(b)
        for n in a:
            np.testing.assert_array_equal(np.sort(a[n]), np.sort(b[n]))
    assert read.symmetry == built.symmetry
    assert read.meta["cavity_volume_exact_m3"] == built.meta["cavity_volume_exact_m3"]


def test_shell_full_and_octant(meshing):
    A, B = 10 * MM, 15 * MM
    octant = meshing.build_shell_mesh(A, B, 2.5 * MM)
    full = meshing.build_shell_mesh(A, B, 2.5 * MM, octant=False)
    assert set(full.boundaries) == {"cavity", "outer"} and full.symmetry == {}
    assert set(octant.boundaries) == {"cavity", "outer", "symmetry_x", "symmetry_y", "symmetry_z"}
    for t in (octant, full):
        assert t.meta["cavity_volume_mesh_m3"] / t.meta["cavity_volume_exact_m3"] == pytest.approx(1, abs=0.05)


def test_bad_parameters(meshing):
    with pytest.raises(GeometryError, match="thickness"):
        meshing.build_actuator_mesh(5 * MM)
    with pytest.raises(meshing.MeshParameterError, match="preset"):
        meshing.build_actuator_mesh(3 * MM, "nope")
    with pytest.raises(meshing.MeshParameterError, match="radius"):
        meshing.build_shell_mesh(2 * MM, 1 * MM, 0.5 * MM)
    with pytest.raises(meshing.MeshParameterError, match="size_m"):
        dataclasses.replace(PRESETS["coarse"], size_m=0.0)


# --- the command line ------------------------------------------------------------------

@pytest.mark.parametrize("extra", [["--thickness", "5"], ["--thickness", "2", "--preset", "nope"], ["--full"]])
def test_cli_bad_arguments_exit_2(capsys, tmp_path, extra):
    from actuator_fe.__main__ import main

    assert main(["meshes", "--out", str(tmp_path), *extra]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "error" in err


def test_cli_argparse_errors_exit_2(tmp_path):
    from actuator_fe.__main__ import main

    for argv in (["meshes"], ["meshes", "--out", str(tmp_path), "--thickness", "abc"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2


def test_cli_builds_a_mesh(meshing, tmp_path):
    from actuator_fe.__main__ import main

    assert main(["meshes", "--out", str(tmp_path), "--thickness", "3.1"]) == 0
    check_actuator(read_msh(tmp_path / "actuator_t3.1_half_coarse.msh"), 3.1, half=True)


def test_committed_full_model_is_the_mirror_of_the_half_model():
    half = load_committed_mesh("actuator_t4.0_half_coarse")
    full = load_committed_mesh("actuator_t4.0_full_coarse")
    n = half.mesh.p.shape[1]
    np.testing.assert_array_equal(full.mesh.p[:, :n], half.mesh.p)
    on_plane = np.abs(half.mesh.p[1]) < 1e-15
    assert full.mesh.p.shape[1] == 2 * n - on_plane.sum()
    np.testing.assert_array_equal(full.mesh.p[1, n:], -half.mesh.p[1, ~on_plane])
    np.testing.assert_array_equal(full.edge("bottom_edge"), half.edge("bottom_edge"))
    for name in ("cavity", "clamp"):
        assert len(full.boundary(name)) == 2 * len(half.boundary(name))
    for name in ("ecoflex", "elite"):
        assert len(full.subdomain(name)) == 2 * len(half.subdomain(name))


@pytest.mark.parametrize("name", ["actuator_t4.0_half_coarse", "actuator_t4.0_full_coarse",
                                  "shell_octant_ratio1.5_level1"])
def test_committed_tetrahedra_are_positively_oriented(name):
    m = load_committed_mesh(name).mesh
    x = m.p[:, m.t]
    a, b, c = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]
    assert np.all(np.einsum("in,in->n", a, np.cross(b, c, axis=0)) > 0)


def test_a_reference_thickness_maps_one_mesh_onto_every_thickness(meshing):
    """With ``reference_thickness_m`` every thickness gets the reference mesh's topology,
    mapped exactly onto its own boxes (the builder's volume checks hold)."""
    preset = dataclasses.replace(PRESETS["coarse"], reference_thickness_m=2.45 * MM)
    meshes = {t: meshing.build_actuator_mesh(t * MM, preset) for t in (1.5, 2.45, 4.0)}
    for t, tagged in meshes.items():
        check_actuator(tagged, t, half=True)
        assert tagged.meta["preset_parameters"]["reference_thickness_m"] == 2.45 * MM
        np.testing.assert_array_equal(tagged.mesh.t, meshes[2.45].mesh.t)
        np.testing.assert_array_equal(tagged.edge("bottom_edge"), meshes[2.45].edge("bottom_edge"))
    assert meshes[1.5].meta["morph_volume_ratio_max"] < 1 + 1e-12 < meshes[4.0].meta["morph_volume_ratio_max"]
    assert meshes[2.45].meta["morph_volume_ratio_min"] == pytest.approx(1.0, abs=1e-12)
    full = meshing.build_actuator_mesh(4.0 * MM, preset, half=False)
    check_actuator(full, 4.0, half=False)
    with pytest.raises(meshing.MeshParameterError, match="reference_thickness_m"):
        dataclasses.replace(PRESETS["coarse"], reference_thickness_m=5 * MM)


def test_presets_without_a_reference_keep_their_parameters():
    """No ``reference_thickness_m`` key when there is none: configuration keys of
    libraries built before the option existed stay valid."""
    assert "reference_thickness_m" not in PRESETS["coarse"].parameters()
    assert set(PRESETS["coarse"].parameters()) == {"size_m", "top_layer_size_m", "top_layer_elements",
                                                    "chamber_region_size_m", "channel_size_m"}


def test_ceiling_edge_refinement_puts_small_elements_on_the_hinge_lines(meshing):
    """``ceiling_edge_size_m`` refines the top layer's hinge lines (the chambers'
    ceiling edges) and nothing far from them; the mesh stays exact and named."""
    plain = PRESETS["coarse"]
    refined = dataclasses.replace(plain, ceiling_edge_size_m=1.0 * MM, ceiling_edge_distance_m=3.0 * MM)
    t_mm = 2.0
    meshes = {name: meshing.build_actuator_mesh(t_mm * MM, p) for name, p in (("plain", plain), ("refined", refined))}
    check_actuator(meshes["refined"], t_mm, half=True)
    geo = meshes["refined"].meta["geometry"]
    ceiling_z = geo["bottom_thickness_m"] + geo["chamber_height_m"]

    def edge_lengths(tagged, near: bool):
        m = tagged.mesh
        mid = 0.5 * (m.p[:, m.edges[0]] + m.p[:, m.edges[1]])
        length = np.linalg.norm(m.p[:, m.edges[0]] - m.p[:, m.edges[1]], axis=0)
        # near a ceiling edge: close to the ceiling plane and to a chamber's side wall
        close = (np.abs(mid[2] - ceiling_z) < 0.5 * MM) & (np.abs(mid[1] - geo["chamber_width_m"] / 2) < 0.5 * MM)
        far = mid[2] < geo["bottom_thickness_m"]  # in the Elite layer, > 3 mm below the ceiling
        return length[close if near else far]

    assert np.median(edge_lengths(meshes["refined"], True)) < 0.6 * np.median(edge_lengths(meshes["plain"], True))
    assert np.median(edge_lengths(meshes["refined"], False)) > 0.8 * np.median(edge_lengths(meshes["plain"], False))
    params = refined.parameters()
    assert params["ceiling_edge_size_m"] == 1.0 * MM and params["ceiling_edge_distance_m"] == 3.0 * MM
    assert "ceiling_edge_size_m" not in plain.parameters()
    with pytest.raises(meshing.MeshParameterError, match="ceiling_edge_size_m"):
        dataclasses.replace(plain, ceiling_edge_size_m=0.0)


def _fillet_nodes_off_their_arc(tagged, geo) -> np.ndarray:
    """For the cavity nodes on the fillets along the chambers' side walls (away from
    the corners), their distance from the fillet's axis less its radius [m]."""
    r, zc, yw = geo.ceiling_fillet_m, geo.chamber_ceiling_z_m, geo.chamber_width_m / 2
    nodes = np.unique(tagged.mesh.facets[:, tagged.boundary("cavity")])
    p = tagged.mesh.p[:, nodes]
    x_in = np.zeros(p.shape[1], dtype=bool)
    for a, b in geo.chamber_x_ranges():
        x_in |= (p[0] > a + r + 1e-9) & (p[0] < b - r - 1e-9)
    on = x_in & (p[1] > yw - r + 1e-9) & (p[2] > zc - r + 1e-9)
    return np.hypot(p[1, on] - (yw - r), p[2, on] - (zc - r)) - r


@pytest.mark.parametrize("reference_mm", [None, 1.5])
def test_rounded_ceiling_edges_are_meshed_on_their_arcs(meshing, reference_mm):
    """``ceiling_fillet_m`` rounds the chambers' ceiling edges: the CAD cavity's volume
    is the closed form (the builder checks it), the cavity nodes on a fillet lie on its
    arc, also after mapping a 1.5 mm mesh onto 4 mm, and the flat facets across the
    arcs take a little more of the cavity than the fillets do, never less."""
    from actuator_fe.geometry import ActuatorGeometry

    r = 1.0 * MM
    preset = dataclasses.replace(PRESETS["coarse"], ceiling_edge_size_m=0.5 * MM,
                                 reference_thickness_m=None if reference_mm is None else reference_mm * MM)
    geo = ActuatorGeometry(thickness_m=4.0 * MM, ceiling_fillet_m=r)
    tagged = meshing.build_actuator_mesh(geo.thickness_m, preset, geometry=geo)
    check_actuator(tagged, 4.0, half=True, geometry=geo)
    meta = tagged.meta
    assert meta["geometry"]["ceiling_fillet_m"] == r
    assert meta["cavity_volume_exact_m3"] == pytest.approx(geo.cavity_volume(half=True), rel=1e-15)
    assert 1.0 < meta["fillet_volume_mesh_m3"] / meta["fillet_volume_exact_m3"] < 1.0 + FILLET_FACET_RATIO
    off = _fillet_nodes_off_their_arc(tagged, geo)
    assert off.size > 20 and np.abs(off).max() < 1e-9 * r
