"""The shipped libraries: `library/actuators.h5` (the default, built by `make library` on
the `library` mesh, 0.75 mm ceiling edges) and `library/actuators-edges.h5` (0.5 mm ceiling
edges, curves to the Gent lock). Their provenance, physics trends, accuracy between
thicknesses, and the paper's Fig. 3 cases simulated with the network on them. Skipped,
with the reason, when a file is absent."""

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from actuator_fe.build import fe_config, library_settings
from actuator_fe.features import curve_plateau
from actuator_fe.library import default_library_path, read_library
from actuator_fe.loo import leave_one_out
from actuator_fe.mesh_presets import PRESETS
from actuator_fe.parts import fingerprint

SHIPPED = default_library_path()
EDGES = SHIPPED.with_name("actuators-edges.h5")


@pytest.fixture(scope="module", params=[SHIPPED, EDGES], ids=["default", "edges"])
def path(request):
    if not request.param.is_file():
        pytest.skip(f"no shipped library at {request.param} (build it with `make library`)")
    return request.param


@pytest.fixture(scope="module")
def lib(path):
    return read_library(path)


def test_provenance_says_how_it_was_built(lib, path):
    a = lib.attrs
    assert a["source"] == "fe" and "actuator_fe library" in a["command"]
    if path == SHIPPED:
        assert a["mesh"]["preset"] == "library" and a["solver"]["gent_stop_fraction"] == 0.98
        assert a["mesh"]["parameters"] == pytest.approx(PRESETS["library"].parameters())
        assert a["solver"]["inertia_correction"] == 1e-4  # the thirteenth session's solver
        assert a["solver"]["snap_line_search"] == "merit"  # the fifteenth session's
        # what `make library` builds today: the key of the default configuration
        assert a["build"]["config_key"] == fingerprint(fe_config("library", library_settings()))
    else:  # rebuilt in the twenty-fourth session with that session's solver, to the lock
        assert a["mesh"]["preset"] == "library-edges" and a["solver"]["gent_stop_fraction"] == 1.0
        assert a["mesh"]["parameters"] == pytest.approx(PRESETS["library-edges"].parameters())
        assert "--mesh library-edges --gent-stop 1.0" in a["command"]
        # built with the continuation's largest step then, 0.5: what
        # `make library PRESET=library-edges GENT_STOP=1.0 MAX_INC=0.5` builds today
        assert a["solver"]["max_increment"] == 0.5
        edges = fe_config("library-edges", library_settings(gent_stop_fraction=1.0, max_increment=0.5))
        assert a["build"]["config_key"] == fingerprint(edges)
    assert a["geometry"]["length_m"] == pytest.approx(0.075)
    assert a["materials"]["ecoflex"]["shear_modulus_Pa"] == pytest.approx(19.43e3)
    assert a["materials"]["elite"]["shear_modulus_Pa"] == pytest.approx(0.375e6)
    assert a["solver"]["curvature_stop"] == 2.0
    assert a["build"]["failed"] == []
    assert len(a["mesh"]["sizes"]) == lib.thickness_m.size


def test_small_and_covers_the_design_range(lib, path):
    assert path.stat().st_size < 3e6
    assert lib.thickness_m[0] == pytest.approx(1.5e-3) and lib.thickness_m[-1] == pytest.approx(4.0e-3)
    assert lib.thickness_m.size >= 8


def test_plateau_pressure_increases_with_thickness(lib):
    plateau = np.array([curve_plateau(c).pressure_Pa for c in lib.raw])
    assert np.all(np.isfinite(plateau)) and np.all(np.diff(plateau) > 0)


def test_curvature_at_fixed_volume_decreases_with_thickness(lib):
    cs = lib.interpolator().curves(lib.thickness_m)
    for frac in (0.25, 0.5, 0.9):
        K = cs.curvature(np.full(lib.thickness_m.shape, frac * lib.dV_max.min()))
        assert np.all(np.diff(K) < 0), (frac, K)


def test_leave_one_out_error_within_target(lib):
    """Each interior thickness predicted from its two neighbours (twice the library's
    spacing, 0.71 mm) within 2 % of its range, over the range both neighbours cover.
    Measured on the shipped 8-thickness library (one mesh mapped onto every t): P 0.36 %,
    K 0.96 % (the twenty-sixth session's build; the `library-plain` build before it: 0.29 %
    and 1.05 %, and 0.30 % and 1.39 % before the inertia correction); on
    the edges library P 0.31 %, K 0.92 % (0.35 % and 0.95 % on its twelfth-session build,
    to dV = 20.97 at most; the 22-thickness library meshed per thickness of the third
    session: P 1.16 %, K 4.37 %)."""
    errs = leave_one_out(lib.thickness_m, lib.dV, lib.P, lib.K)
    print(f"\nleave-one-out: max P {max(e.P_rel for e in errs):.2%}, max K {max(e.K_rel for e in errs):.2%}")
    assert max(e.P_rel for e in errs) < 0.02 and max(e.K_rel for e in errs) < 0.02


def test_raw_points_resolve_each_curve_in_volume(lib):
    """The volume direction's counterpart of leave-one-out: each curve's PCHIP through
    every other valid raw point (twice the solver's spacing, up to 1.0 in dV) predicts the
    points left out within 1 % of the row's range. Measured: P 0.39 %, K 0.17 % on the
    default file (P 0.30 %, K 0.30 % on the `library-plain` file before it), P 0.25 %, K 0.13 % on the edges file (the largest P errors at the
    plateau's knee near dV = 1.5). At the solver's own spacing the error is smaller still: a t = 2.9 mm
    `coarse` curve at max_increment 0.5 against one at 0.25 differs by at most 0.11 % in P
    and 0.06 % in K (docs/fe-convergence.md, "Twenty-third session")."""
    worst_p = worst_k = 0.0
    for c in lib.raw:
        dv, p, k = c.valid_points()
        dV, P, K = dv / lib.v0_m3, p / lib.G_Pa, k / lib.kappa_ref_per_m
        keep = np.zeros(dV.size, bool)
        keep[::2] = keep[-1] = True
        for y, name in ((P, "P"), (K, "K")):
            err = np.abs(PchipInterpolator(dV[keep], y[keep])(dV[~keep]) - y[~keep]).max() / np.ptp(y)
            if name == "P":
                worst_p = max(worst_p, err)
            else:
                worst_k = max(worst_k, err)
    print(f"\nevery other raw point: max P {worst_p:.2%}, max K {worst_k:.2%} of the row's range")
    assert worst_p < 0.01 and worst_k < 0.01


def test_one_mesh_topology_for_every_thickness(lib):
    """The smoothness in t comes from the mapped mesh: every curve has the same dofs."""
    preset = PRESETS[lib.attrs["mesh"]["preset"]]  # `library`: meshed at 2.75 mm, `library-edges` at 1.5
    assert lib.attrs["mesh"]["parameters"]["reference_thickness_m"] == pytest.approx(preset.reference_thickness_m)
    assert len({c.meta["n_dofs"] for c in lib.raw}) == 1


@pytest.fixture(scope="module")
def fig3(path):
    from actuator_fe.library_report import fig3_results

    return fig3_results(path)


def _kmax(res):
    return [a["kappa_max_per_m"] for a in res["actuators"]]


def _tmax(res):
    return [a["t_at_max_s"] for a in res["actuators"]]


def test_fig3_cases_run_inside_the_library(fig3):
    for name, res in fig3.items():
        assert res["rc"] == 0, (name, res["message"])
        assert len(res["actuators"]) == 2


def test_fig3c_both_bend_nearly_together(fig3):
    """Paper: both to about 40 1/m together. Measured on the shipped library: 18.8 and
    16.4 1/m, peaks 0.26 s apart (the FE actuators bend about half as much); on the
    edges library 19.3 and 16.2 1/m, 0.35 s apart."""
    k1, k2 = _kmax(fig3["fig3c"])
    t1, t2 = _tmax(fig3["fig3c"])
    assert k2 == pytest.approx(k1, rel=0.25) and abs(t2 - t1) < 1.0
    assert k1 == pytest.approx(18.8, rel=0.1)


def test_fig3d_actuator_2_bends_later_and_less(fig3):
    (k1, k2), (t1, t2) = _kmax(fig3["fig3d"]), _tmax(fig3["fig3d"])
    assert k2 < k1 and t2 > t1
    assert k1 > _kmax(fig3["fig3c"])[0]  # actuator 1 bends more than in case (c)


def test_fig3e_both_reach_the_same_curvature_at_different_times(fig3):
    """Paper: both about 45 1/m, at different times. Measured: 22.9 and 23.7 1/m, peaks
    at 2.50 s and 4.41 s (edges library: 23.2 and 23.8 1/m, 2.50 s and 4.44 s)."""
    (k1, k2), (t1, t2) = _kmax(fig3["fig3e"]), _tmax(fig3["fig3e"])
    assert k2 == pytest.approx(k1, rel=0.1) and t2 - t1 > 1.0


def test_report_tells_the_gent_check_from_a_newton_failure_near_the_lock():
    """Both end a curve as `gent_limit`; the report says which, with the fraction reached."""
    from actuator_fe.library_report import stop_text

    lib = read_library(SHIPPED)
    texts = {round(c.thickness_m * 1e3, 3): stop_text(c) for c in lib.raw}
    assert texts[4.0] == "gent_limit (Newton failed near the lock, 0.970)"
    assert texts[3.643] == "gent_limit (Newton failed near the lock, 0.962)"
    # the six thinner curves stop at the 0.98 check, each at the first point past it
    for t_mm in (1.5, 1.857, 2.214, 2.571, 2.929, 3.286):
        head, fraction = texts[t_mm].rstrip(")").rsplit(", ", 1)
        assert head == "gent_limit (Gent check" and 0.98 <= float(fraction) < 0.981, texts[t_mm]
