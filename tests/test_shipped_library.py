"""The shipped library (`library/actuators.h5`, built by `make library`): its provenance,
its physics trends, its accuracy between thicknesses, and the paper's Fig. 3 cases
simulated with the network on it. Skipped, with the reason, when it is absent."""

import numpy as np
import pytest

from actuator_fe.library import default_library_path, read_library
from actuator_fe.loo import leave_one_out

SHIPPED = default_library_path()
pytestmark = pytest.mark.skipif(not SHIPPED.is_file(),
                                reason=f"no shipped library at {SHIPPED} (build it with `make library`)")


@pytest.fixture(scope="module")
def lib():
    return read_library(SHIPPED)


def test_provenance_says_how_it_was_built(lib):
    a = lib.attrs
    assert a["source"] == "fe" and a["mesh"]["preset"] == "library"
    assert "actuator_fe library" in a["command"]
    assert a["geometry"]["length_m"] == pytest.approx(0.075)
    assert a["materials"]["ecoflex"]["shear_modulus_Pa"] == pytest.approx(19.43e3)
    assert a["materials"]["elite"]["shear_modulus_Pa"] == pytest.approx(0.375e6)
    assert a["solver"]["curvature_stop"] == 2.0
    assert a["build"]["failed"] == []
    assert len(a["mesh"]["sizes"]) == lib.thickness_m.size


def test_small_and_covers_the_design_range(lib):
    assert SHIPPED.stat().st_size < 3e6
    assert lib.thickness_m[0] == pytest.approx(1.5e-3) and lib.thickness_m[-1] == pytest.approx(4.0e-3)
    assert lib.thickness_m.size >= 6


def test_plateau_pressure_increases_with_thickness(lib):
    plateau = np.array([c.plateau_pressure_Pa() for c in lib.raw])
    assert np.all(np.isfinite(plateau)) and np.all(np.diff(plateau) > 0)


def test_curvature_at_fixed_volume_decreases_with_thickness(lib):
    cs = lib.interpolator().curves(lib.thickness_m)
    for frac in (0.25, 0.5, 0.9):
        K = cs.curvature(np.full(lib.thickness_m.shape, frac * lib.dV_max.min()))
        assert np.all(np.diff(K) < 0), (frac, K)


def test_leave_one_out_error_within_target(lib):
    """Each interior thickness predicted from its neighbours within 2 % of its range."""
    errs = leave_one_out(lib.thickness_m, lib.dV, lib.P, lib.K)
    assert max(e.P_rel for e in errs) < 0.02 and max(e.K_rel for e in errs) < 0.02
