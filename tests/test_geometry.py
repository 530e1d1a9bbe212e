"""The PneuNet geometry of Table S1 (SPEC.md section 2): derived lengths and volumes."""

import math

import numpy as np
import pytest

from actuator_fe.geometry import ActuatorGeometry, GeometryError, box_breakpoints, morph_points

MM = 1e-3


def test_chamber_length_at_the_ends_of_the_range():
    assert ActuatorGeometry(thickness_m=4.0 * MM).chamber_length_m == pytest.approx(4.0 * MM, rel=1e-12)
    assert ActuatorGeometry(thickness_m=1.5 * MM).chamber_length_m == pytest.approx(5.25 * MM, rel=1e-12)


def test_cavity_volume_is_the_papers_v0_at_4_mm():
    g = ActuatorGeometry(thickness_m=4.0 * MM)
    assert g.cavity_volume() == pytest.approx(4078.125 * MM**3, rel=1e-12)
    assert g.cavity_volume(half=True) == pytest.approx(0.5 * 4078.125 * MM**3, rel=1e-12)


@pytest.mark.parametrize("t_mm", [1.5, 2.1, 2.9, 4.0])
def test_derived_lengths(t_mm):
    g = ActuatorGeometry(thickness_m=t_mm * MM)
    assert g.width_m == pytest.approx((16.5 + 4 * t_mm) * MM)
    assert g.height_m == pytest.approx((7.5 + 3 * t_mm) * MM)
    assert g.wall_thickness_m == g.bottom_thickness_m == pytest.approx(2 * t_mm * MM)
    assert g.channel_height_m == pytest.approx(1.875 * MM)
    x = g.chamber_x_ranges()
    assert x.shape == (8, 2)
    assert x[0, 0] == pytest.approx((2 * t_mm + 3.0) * MM)
    np.testing.assert_allclose(np.diff(x[:, 0]), g.chamber_length_m + g.gap_m)
    # symmetric in x: the last chamber ends t_w + d_c before the free end
    assert g.length_m - x[-1, 1] == pytest.approx(x[0, 0])
    ch = g.channel_x_ranges()
    np.testing.assert_array_equal(ch[:, 0], x[:-1, 1])  # the boxes touch exactly
    np.testing.assert_array_equal(ch[:, 1], x[1:, 0])


@pytest.mark.parametrize("t_mm", [1.5, 2.9, 4.0])
def test_volumes_add_up_to_the_outer_box(t_mm):
    g = ActuatorGeometry(thickness_m=t_mm * MM)
    for half in (True, False):
        total = g.elite_volume(half) + g.ecoflex_volume(half) + g.cavity_volume(half)
        assert total == pytest.approx(g.outer_box(half).volume, rel=1e-12)
        assert sum(b.volume for b in g.cavity_boxes(half)) == pytest.approx(g.cavity_volume(half), rel=1e-12)
    assert g.outer_box(half=False).volume == pytest.approx(2 * g.outer_box(half=True).volume)


def test_cavity_boxes_lie_inside_the_ecoflex_and_above_the_elite():
    g = ActuatorGeometry(thickness_m=2.9 * MM)
    eco = g.ecoflex_box(half=False)
    for b in g.cavity_boxes(half=False):
        assert all(lo >= elo - 1e-15 for lo, elo in zip(b.lo, eco.lo))
        assert all(hi <= ehi + 1e-15 for hi, ehi in zip(b.hi, eco.hi))
        assert b.lo[2] == g.elite_box(half=False).hi[2]  # the floor is the interface
        assert math.isclose(b.lo[1], -b.hi[1])  # centred at y = 0


@pytest.mark.parametrize("bad", [1.0e-3, 4.5e-3, -2e-3, float("nan"), 2.9])
def test_bad_thickness_is_an_error_naming_it(bad):
    with pytest.raises(GeometryError, match="thickness"):
        ActuatorGeometry(thickness_m=bad)
    assert issubclass(GeometryError, ValueError)


def test_geometry_is_frozen_and_keyword_only():
    g = ActuatorGeometry(thickness_m=3e-3)
    with pytest.raises(AttributeError):
        g.thickness_m = 2e-3
    with pytest.raises(TypeError):
        ActuatorGeometry(3e-3)


# --- mapping a mesh of one thickness onto another -------------------------------------------


def test_box_breakpoints_are_the_faces_of_the_boxes():
    g = ActuatorGeometry(thickness_m=2.0e-3)
    x, y, z = box_breakpoints(g)
    assert len(x) == 2 + 2 * g.n_chambers  # both ends, every chamber's two faces
    np.testing.assert_allclose(y, [0.0, 1.5e-3, 8.25e-3, g.width_m / 2], rtol=1e-12)
    np.testing.assert_allclose(z, [0.0, 4e-3, 4e-3 + 1.875e-3, 4e-3 + 7.5e-3, g.height_m], rtol=1e-12)


def test_morph_points_maps_faces_onto_faces_and_is_the_identity_on_itself():
    src, dst = ActuatorGeometry(thickness_m=2.45e-3), ActuatorGeometry(thickness_m=4.0e-3)
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 1, (200, 3)) * [src.length_m, src.width_m / 2, src.height_m]
    np.testing.assert_allclose(morph_points(pts, src, src), pts, rtol=0, atol=1e-17)
    for axis, (a, b) in enumerate(zip(box_breakpoints(src), box_breakpoints(dst))):
        on = np.zeros((len(a), 3))
        on[:, axis] = a
        np.testing.assert_allclose(morph_points(on, src, dst)[:, axis], b, rtol=0, atol=1e-15)
    # monotone in each coordinate: the order of the nodes along every axis is kept
    moved = morph_points(pts, src, dst)
    for axis in range(3):
        assert np.all(np.argsort(pts[:, axis]) == np.argsort(moved[:, axis]))
    # a chamber's inside lands inside the same chamber of the target
    (a0, a1), (b0, b1) = src.chamber_x_ranges()[3], dst.chamber_x_ranges()[3]
    mid = morph_points(np.array([[(a0 + a1) / 2, 1e-3, src.chamber_floor_z_m + 1e-3]]), src, dst)
    assert b0 < mid[0, 0] < b1 and mid[0, 2] == pytest.approx(dst.chamber_floor_z_m + 1e-3, rel=1e-12)


def test_without_fillets_the_volumes_are_spec_mds():
    sharp = ActuatorGeometry(thickness_m=2.9 * MM)
    assert sharp.ceiling_fillet_m == 0.0 and sharp.fillet_volume() == 0.0
    assert box_breakpoints(sharp)[0].size == box_breakpoints(ActuatorGeometry(thickness_m=4.0 * MM))[0].size


@pytest.mark.parametrize("t_mm, r_mm", [(1.5, 0.5), (4.0, 1.0), (2.9, 1.9)])
def test_fillet_volume_is_the_integral_of_the_rounded_cross_sections(t_mm, r_mm):
    """At height s into the fillets (s in [0, r] below the ceiling) each chamber's
    cross-section is its l_c x w_c rectangle shrunk by a(s) = r - sqrt(r^2 - s^2) on
    every side (the fillets mitred at the corners); what they take from the cavity is
    the integral of the area lost, by quadrature here against the closed form."""
    from scipy.integrate import quad

    g = ActuatorGeometry(thickness_m=t_mm * MM, ceiling_fillet_m=r_mm * MM)
    r, lc, wc = g.ceiling_fillet_m, g.chamber_length_m, g.chamber_width_m

    def lost(s):
        a = r - math.sqrt(r * r - s * s)
        return lc * wc - (lc - 2 * a) * (wc - 2 * a)

    per_chamber = quad(lost, 0.0, r, epsabs=0, epsrel=1e-13)[0]
    assert g.fillet_volume() == pytest.approx(g.n_chambers * per_chamber, rel=1e-11)
    assert g.fillet_volume(half=True) == pytest.approx(g.fillet_volume() / 2, rel=1e-15)
    sharp = ActuatorGeometry(thickness_m=t_mm * MM)
    assert g.cavity_volume() == pytest.approx(sharp.cavity_volume() - g.fillet_volume(), rel=1e-14)
    assert g.ecoflex_volume(half=True) == pytest.approx(sharp.ecoflex_volume(half=True) + g.fillet_volume(half=True),
                                                        rel=1e-14)


@pytest.mark.parametrize("bad", [-1e-4, float("nan"), 2.0 * MM, "0.5"])
def test_a_bad_fillet_radius_is_an_error_naming_it(bad):
    # at t = 4 mm the chambers are 4 mm long: the largest radius is below 2 mm
    with pytest.raises(GeometryError, match="ceiling_fillet_m"):
        ActuatorGeometry(thickness_m=4.0 * MM, ceiling_fillet_m=bad)


def test_morph_translates_the_fillets():
    """With fillets, each chamber's first and last r in x are mapped by a translation,
    so a point on a fillet's arc lands on the same arc of the target's fillet."""
    r = 0.5 * MM
    src = ActuatorGeometry(thickness_m=1.5 * MM, ceiling_fillet_m=r)
    dst = ActuatorGeometry(thickness_m=4.0 * MM, ceiling_fillet_m=r)
    (x0s, x1s), (x0d, x1d) = src.chamber_x_ranges()[3], dst.chamber_x_ranges()[3]
    theta = np.linspace(0.0, np.pi / 2, 7)
    zc_s, zc_d = src.chamber_ceiling_z_m, dst.chamber_ceiling_z_m
    # the end fillet at x0 (axis along y at x0 + r, z_c - r), and the one at x1
    for xs, xd, sign in ((x0s, x0d, 1.0), (x1s, x1d, -1.0)):
        arc = np.column_stack([xs + sign * r * (1 - np.cos(theta)), np.full(7, 3 * MM),
                               zc_s - r + r * np.sin(theta)])
        mapped = morph_points(arc, src, dst)
        np.testing.assert_allclose(mapped[:, 0] - xd, sign * r * (1 - np.cos(theta)), atol=1e-15)
        np.testing.assert_allclose(mapped[:, 2] - (zc_d - r), r * np.sin(theta), atol=1e-15)
