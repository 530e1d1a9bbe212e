"""Materials: stresses and tangents against finite differences; constants of SPEC.md."""

import math

import numpy as np
import pytest

from actuator_fe.materials import (Gent, NeoHookean, cofactor, determinant, ecoflex, elite_double,
                                   point_response)


def _total_energy(material, F, p):
    r = point_response(material, F, p, tangent=False)
    return r.energy + p * (determinant(F) - 1.0)


@pytest.mark.parametrize("material", [ecoflex(), elite_double(), Gent(shear_modulus_Pa=2.0, locking_parameter=3.0)])
def test_stress_and_tangent_match_finite_differences(material):
    rng = np.random.default_rng(3)
    F = np.eye(3)[:, :, None] + 0.15 * rng.standard_normal((3, 3, 6))
    p = 1e3 * rng.standard_normal(6)
    r = point_response(material, F, p)
    h = 1e-6
    P_fd = np.zeros_like(F)
    A_fd = np.zeros_like(r.tangent)
    for k in range(3):
        for L in range(3):
            dF = np.zeros_like(F)
            dF[k, L] = h
            P_fd[k, L] = (_total_energy(material, F + dF, p) - _total_energy(material, F - dF, p)) / (2 * h)
            A_fd[:, :, k, L] = (point_response(material, F + dF, p, False).stress
                                - point_response(material, F - dF, p, False).stress) / (2 * h)
    assert np.abs(P_fd - r.stress).max() < 1e-7 * np.abs(r.stress).max()
    assert np.abs(A_fd - r.tangent).max() < 1e-7 * np.abs(r.tangent).max()
    # major symmetry of the tangent (it is a Hessian)
    assert np.allclose(r.tangent, r.tangent.transpose(2, 3, 0, 1, 4), rtol=0, atol=1e-9 * np.abs(r.tangent).max())


def test_small_strain_shear_modulus():
    for material in (ecoflex(), elite_double()):
        gamma = 1e-6
        F = np.eye(3)[:, :, None].copy()
        F[0, 1, 0] = gamma
        P = point_response(material, F, np.zeros(1)).stress
        assert P[0, 1, 0] / gamma == pytest.approx(material.shear_modulus_Pa, rel=1e-5)


def test_constants_of_spec():
    assert ecoflex().shear_modulus_Pa == 19.43e3 and ecoflex().locking_parameter == 37.54
    assert elite_double().bulk_modulus_Pa == pytest.approx(937.3e6, rel=1e-4)
    assert ecoflex().inverse_bulk_modulus == 0.0
    assert NeoHookean(shear_modulus_Pa=1.0, bulk_modulus_Pa=math.inf).inverse_bulk_modulus == 0.0


def test_invalid_parameters_raise():
    with pytest.raises(ValueError, match="shear_modulus_Pa"):
        Gent(shear_modulus_Pa=-1.0, locking_parameter=3.0)
    with pytest.raises(ValueError, match="poisson_ratio"):
        NeoHookean.from_poisson_ratio(shear_modulus_Pa=1.0, poisson_ratio=0.5)
    with pytest.raises(TypeError):
        Gent(1.0, 2.0)  # keyword-only


def test_cofactor_and_determinant():
    rng = np.random.default_rng(0)
    F = rng.standard_normal((3, 3, 4))
    for k in range(4):
        assert determinant(F)[k] == pytest.approx(np.linalg.det(F[:, :, k]))
        assert np.allclose(cofactor(F)[:, :, k], np.linalg.det(F[:, :, k]) * np.linalg.inv(F[:, :, k]).T)
