"""Thick incompressible spherical shell (B/A = 1.5, octant with three symmetry planes)
inflated through its pressure maximum to a cavity stretch >= 2.2, against the closed
forms: neo-Hookean (SPEC.md section 4) and Gent (quadrature of the shell integral).

The error is measured at the computed points (the stretch ``la`` from the computed
cavity volume over the meshed undeformed one) relative to the peak pressure. The
committed meshes halve the element size level by level; the fitted convergence rate in
the element size is printed and must lie in a band around 2 (P2 on a facetted sphere:
the geometric error is O(h^2)).
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from actuator_fe.closed_forms import gent_sphere_pressure, neo_hookean_sphere_pressure
from actuator_fe.materials import Gent, NeoHookean
from actuator_fe.mesh_io import load_committed_mesh
from actuator_fe.solver import InflationSettings, inflate

RATIO = 1.5
G = 19.43e3
JM = 37.54
SETTINGS = InflationSettings(max_volume_change=9.7, initial_increment=0.2, max_increment=1.0)


def _material(kind):
    if kind == "neo-hookean":
        return NeoHookean(shear_modulus_Pa=G, bulk_modulus_Pa=math.inf)
    return Gent(shear_modulus_Pa=G, locking_parameter=JM)


def _exact(kind, la):
    if kind == "neo-hookean":
        return neo_hookean_sphere_pressure(la, RATIO, G)
    return gent_sphere_pressure(la, RATIO, G, JM)


def _peak(la, p):
    """Location and value of the maximum by a parabola through the three best points."""
    i = int(np.clip(np.argmax(p), 1, p.size - 2))
    c = np.polyfit(la[i - 1:i + 2], p[i - 1:i + 2], 2)
    x = -c[1] / (2 * c[0])
    return x, np.polyval(c, x)


def _study(kind, levels):
    rows = []
    for level in levels:
        tm = load_committed_mesh(f"shell_octant_ratio1.5_level{level}")
        r = inflate(tm, {"solid": _material(kind)}, SETTINGS)
        assert r.success, r.message
        assert r.volume_factor == 8
        la = np.cbrt(r.cavity_volume_m3 / r.cavity_volume_m3[0])
        pex = _exact(kind, la)
        la_fine = np.linspace(1.0, la[-1], 4001)
        p_fine = _exact(kind, la_fine)
        p_peak = p_fine.max()
        err = np.max(np.abs(r.pressure_Pa - pex)) / p_peak
        la_max, p_max = _peak(la, r.pressure_Pa)
        rows.append(dict(level=level, h=tm.meta["size_m"], dofs=r.n_dofs, err=err, la_end=la[-1],
                         la_max=la_max, la_max_exact=la_fine[np.argmax(p_fine)], p_max=p_max / G,
                         p_max_exact=p_peak / G, steps=len(la) - 1, its=r.newton_iterations[1:].mean(),
                         wall=r.wall_time_s))
    h = np.array([row["h"] for row in rows])
    e = np.array([row["err"] for row in rows])
    rate = np.polyfit(np.log(h), np.log(e), 1)[0]
    print(f"\n{kind} sphere B/A = {RATIO}:")
    for row in rows:
        print("  level {level}: h = {h:.3e} m, {dofs} dofs, max |p - p_exact| / p_peak = {err:.4%}, "
              "peak at la = {la_max:.4f} (exact {la_max_exact:.4f}), P_max = {p_max:.4f} "
              "(exact {p_max_exact:.4f}), la_end = {la_end:.3f}, {steps} steps, "
              "{its:.2f} Newton its/step, {wall:.1f} s".format(**row))
    print(f"  fitted convergence rate in h: {rate:.2f}")
    return rows, rate


def _check(rows, rate):
    finest = rows[-1]
    assert finest["la_end"] >= 2.2
    assert finest["err"] < 0.01
    assert abs(finest["la_max"] / finest["la_max_exact"] - 1) < 0.02
    assert abs(finest["p_max"] / finest["p_max_exact"] - 1) < 0.01
    assert all(a["err"] > b["err"] for a, b in zip(rows, rows[1:]))
    assert 1.4 < rate < 2.8


@pytest.mark.parametrize("kind", ["neo-hookean", "gent"])
def test_sphere_matches_closed_form(kind):
    _check(*_study(kind, levels=(1, 2)))


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["neo-hookean", "gent"])
def test_sphere_convergence_three_levels(kind):
    _check(*_study(kind, levels=(1, 2, 3)))


def test_spec_peak_of_the_closed_form():
    la = np.linspace(1.0, 3.0, 200001)
    for ratio, la_max, p_max in ((1.5, 1.6034, 0.4935), (2.0, 1.8281, 0.8164)):
        p = neo_hookean_sphere_pressure(la, ratio, 1.0)
        assert la[np.argmax(p)] == pytest.approx(la_max, abs=1e-3)
        assert p.max() == pytest.approx(p_max, abs=1e-4)


def test_gent_quadrature_tends_to_neo_hookean():
    la = np.linspace(1.0, 3.0, 50)
    p_nh = neo_hookean_sphere_pressure(la, RATIO, 1.0)
    assert np.abs(gent_sphere_pressure(la, RATIO, 1.0, 1e10) - p_nh).max() < 1e-9
    # a finite Jm stiffens: higher pressure at every stretch > 1
    assert np.all(gent_sphere_pressure(la[1:], RATIO, 1.0, JM) > p_nh[1:])
    # the inner wall locks at 2 la^2 + la^-4 - 3 = Jm
    assert np.isnan(gent_sphere_pressure(4.6, RATIO, 1.0, JM))


def test_gent_limit_stops_the_curve():
    """A Gent shell with a small Jm stiffens without bound; the run stops with the
    reason recorded (a result, not an exception)."""
    tm = load_committed_mesh("shell_octant_ratio1.5_level1")
    jm = 2.0
    r = inflate(tm, {"solid": Gent(shear_modulus_Pa=G, locking_parameter=jm)},
                InflationSettings(max_volume_change=9.7, initial_increment=0.2, max_increment=1.0,
                                  gent_stop_fraction=0.9))
    assert r.success and r.stop_reason == "gent_limit"
    assert r.gent_fraction[-1] >= 0.9 and np.all(r.gent_fraction[:-1] < 0.9)
    la = np.cbrt(r.cavity_volume_m3 / r.cavity_volume_m3[0])
    # on the closed-form curve away from the lock (close to it the pressure is
    # singular in the inner-wall stretch, which the quadrature points sample coarsely)
    far = r.gent_fraction < 0.6
    pex = gent_sphere_pressure(la[far], RATIO, G, jm)
    assert far.sum() >= 4
    assert np.max(np.abs(r.pressure_Pa[far] - pex) / pex.max()) < 0.02


def test_superlu_fallback_gives_the_pardiso_curve():
    """Without PARDISO (no inertia to check) the solver falls back to SuperLU with the
    default settings, inertia correction included, and traces the same curve."""
    from actuator_fe.linsolve import pardiso_available

    tm = load_committed_mesh("shell_octant_ratio1.5_level1")
    s = replace(SETTINGS, max_volume_change=3.0)
    r = inflate(tm, {"solid": _material("neo-hookean")}, replace(s, linear_solver="superlu"))
    assert r.success and r.timings["linear_solver"] == "superlu"
    assert r.timings["n_inertia_corrections"] == 0
    la = np.cbrt(r.cavity_volume_m3 / r.cavity_volume_m3[0])
    p_peak = neo_hookean_sphere_pressure(np.linspace(1.0, 3.0, 2001), RATIO, G).max()
    assert np.max(np.abs(r.pressure_Pa - _exact("neo-hookean", la))) / p_peak < 0.05
    if pardiso_available():
        ref = inflate(tm, {"solid": _material("neo-hookean")}, s)
        np.testing.assert_allclose(r.volume_change_m3, ref.volume_change_m3, rtol=1e-9)
        np.testing.assert_allclose(r.pressure_Pa, ref.pressure_Pa, rtol=1e-6)


@pytest.fixture(scope="module")
def gent_default_solver():
    """The level-1 Gent shell to dV = 3 with the solver's default linear algebra
    (PARDISO's single-precision factors): (mesh, settings, curve)."""
    from actuator_fe.linsolve import pardiso_available

    if not pardiso_available():
        pytest.skip("pypardiso/MKL not installed")
    tm = load_committed_mesh("shell_octant_ratio1.5_level1")
    s = replace(SETTINGS, max_volume_change=3.0)
    return tm, s, inflate(tm, {"solid": _material("gent")}, s)


def test_single_precision_factors_trace_the_double_precision_curve(gent_default_solver):
    """The default single-precision factors (refined once in double) give the curve of
    double-precision factors: the same steps, and states equal to the residual
    tolerance; 'double' is the older solver's key."""
    tm, s, single = gent_default_solver
    double = inflate(tm, {"solid": _material("gent")}, replace(s, factor_precision="double"))
    assert single.success and double.success
    # the chord steps' solves (stale factors) are not refined, every other one is
    assert single.timings["n_chord_iterations"] > 0
    assert single.timings["n_refine_steps"] == single.timings["n_solve"] - single.timings["n_chord_iterations"] > 0
    assert double.timings["n_refine_steps"] == 0
    np.testing.assert_allclose(single.volume_change_m3, double.volume_change_m3, rtol=1e-12)
    np.testing.assert_allclose(single.pressure_Pa, double.pressure_Pa, rtol=1e-6)
    np.testing.assert_array_equal(single.newton_iterations, double.newton_iterations)
    assert s.parameters()["factor_precision"] == "single"
    assert "factor_precision" not in replace(s, factor_precision="double").parameters()


def test_refining_the_chord_steps_changes_rounding_only(gent_default_solver):
    """Refining the chord steps' solves too (``refine_stale_solves``, the solver before
    the twenty-eighth session) takes the same steps and iterations to the same states,
    with more solves refined. The setting is left out of the configuration key."""
    tm, s, chord_once = gent_default_solver
    every = inflate(tm, {"solid": _material("gent")}, replace(s, refine_stale_solves=True))
    assert chord_once.success and every.success
    assert every.timings["n_refine_steps"] == every.timings["n_solve"]
    assert chord_once.timings["n_refine_steps"] < every.timings["n_refine_steps"]
    np.testing.assert_array_equal(chord_once.newton_iterations, every.newton_iterations)
    np.testing.assert_allclose(chord_once.volume_change_m3, every.volume_change_m3, rtol=1e-12)
    np.testing.assert_allclose(chord_once.pressure_Pa, every.pressure_Pa, rtol=1e-6)
    assert "refine_stale_solves" not in s.parameters()
    assert s.parameters() == replace(s, refine_stale_solves=True).parameters()
