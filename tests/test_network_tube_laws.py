"""Tube laws: the minor-loss quadratic root against the explicit pressure drop."""

import math

import numpy as np
import pytest

from actuator_fe.constants import G_PA
from network.fluid import AIR, T_MAX_S, flow_scale_m3_s, inertia_parameter, xi_coefficient
from network.tube_laws import (PAPER_MINOR_LOSSES, MinorLosses, TubeLawError, equivalent_length,
                               explicit_pressure_drop, length_for_xi, reynolds_number,
                               tube_coefficients, tube_flow, tube_flow_slope)


def test_xi_coefficient_matches_paper():
    assert xi_coefficient(AIR, 25.0) == pytest.approx(2.98309e15, rel=1e-5)


def test_inertia_parameter_of_paper_tube():
    # Table S2 tube (R = 0.381 mm) in air: eps of order 5e-5 with rho = 1.204 kg/m^3
    assert inertia_parameter(0.381e-3) == pytest.approx(0.381e-3**2 * 1.204 / (8 * 1.568e-5 * 25))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_quadratic_root_reproduces_explicit_pressure_drop(sign):
    rng = np.random.default_rng(7)
    n = 400
    radius = rng.uniform(0.1e-3, 0.79375e-3, n)
    length = rng.uniform(0.01, 1.5, n)
    q = sign * 10 ** rng.uniform(-10, -4, n)                     # m^3/s
    dp = explicit_pressure_drop(q, radius, length)
    xi0, beta = tube_coefficients("minor-loss", length_m=length, radius_m=radius)
    Q = tube_flow(dp / G_PA, xi0, beta)
    np.testing.assert_allclose(Q * flow_scale_m3_s(T_MAX_S), q, rtol=1e-10)


def test_equivalent_length_form_equals_explicit_drop():
    rng = np.random.default_rng(3)
    radius = rng.uniform(0.1e-3, 0.79e-3, 50)
    length = rng.uniform(0.01, 1.0, 50)
    q = 10 ** rng.uniform(-9, -5, 50)
    l_eq = equivalent_length(q, radius, length)
    poiseuille = 8 * AIR.viscosity_Pa_s * l_eq * q / (math.pi * radius**4)
    np.testing.assert_allclose(poiseuille, explicit_pressure_drop(q, radius, length), rtol=1e-12)
    # and its inverse
    xi = xi_coefficient() * radius**4 / l_eq
    np.testing.assert_allclose(length_for_xi(xi, radius, q), length, rtol=1e-10)


def test_zero_loss_coefficients_reduce_to_poiseuille():
    zero = MinorLosses(entrance=0, contraction_turbulent=0, contraction_laminar=0,
                       expansion=0, exit=0, bend=0)
    radius = np.array([0.127e-3, 0.381e-3, 0.5e-3])
    length = np.array([0.05, 0.1, 0.9])
    xi0, beta = tube_coefficients("minor-loss", length_m=length, radius_m=radius, losses=zero)
    xp, bp = tube_coefficients("poiseuille", length_m=length, radius_m=radius)
    np.testing.assert_allclose(xi0, xp, rtol=1e-14)
    assert np.all(beta == 0) and np.all(bp == 0)
    np.testing.assert_allclose(xp, 2.98309e15 * radius**4 / length, rtol=1e-5)
    dp = np.array([0.3, -1.0, 2.0])
    np.testing.assert_allclose(tube_flow(dp, xi0, beta), xp * dp, rtol=1e-14)


def test_connector_bore_has_no_contraction_losses():
    k = PAPER_MINOR_LOSSES.coefficients(0.79375e-3, 500.0)
    np.testing.assert_allclose(k, [0.78, 0.0, 0.0, 1.0, 1.5], atol=1e-14)
    k = PAPER_MINOR_LOSSES.coefficients(0.381e-3, 100.0)
    c = (0.79375 / 0.381) ** 4 - 1
    assert k[1] == pytest.approx((1.2 + 1.6) * c)
    assert k[2] == pytest.approx(2 * (1 - (0.381 / 0.79375) ** 4))


def test_flow_slope_is_the_derivative():
    xi0, beta = tube_coefficients("minor-loss", length_m=0.1, radius_m=0.381e-3)
    dp = np.linspace(-3, 3, 12)          # excludes 0, where |dP| has a kink
    assert tube_flow_slope(0.0, xi0, beta) == pytest.approx(xi0)
    h = 1e-6
    fd = (tube_flow(dp + h, xi0, beta) - tube_flow(dp - h, xi0, beta)) / (2 * h)
    np.testing.assert_allclose(tube_flow_slope(dp, xi0, beta), fd, rtol=1e-6)


def test_reynolds_number():
    q = 1e-5
    assert reynolds_number(q, 0.381e-3) == pytest.approx(2 * 1.204 * q / (1.568e-5 * math.pi * 0.381e-3))


@pytest.mark.parametrize("kwargs", [dict(tube_law="bogus", conductance=1.0),
                                    dict(tube_law="xi"),
                                    dict(tube_law="xi", conductance=-1.0),
                                    dict(tube_law="poiseuille", length_m=0.1),
                                    dict(tube_law="minor-loss", length_m=0.0, radius_m=1e-4),
                                    dict(tube_law="minor-loss", length_m=0.1, radius_m=-1e-4)])
def test_bad_tube_parameters_raise(kwargs):
    with pytest.raises(TubeLawError):
        tube_coefficients(**kwargs)


def test_printed_minor_loss_law_counts_every_minor_loss_half():
    """'minor-loss-printed' (the paper's Eq. S20 as printed, R for D): its minor-loss
    length R sum(K) / f_D is half the standard one at every flow, from the explicit sum
    of the five K-values, and the Poiseuille part is the same."""
    from network.tube_laws import losses_for_law

    rng = np.random.default_rng(11)
    radius = rng.uniform(0.1e-3, 0.79e-3, 60)
    length = rng.uniform(0.01, 1.0, 60)
    q = 10 ** rng.uniform(-9, -4.5, 60)
    Q = q / flow_scale_m3_s(T_MAX_S)
    xi = {}
    for law in ("poiseuille", "minor-loss", "minor-loss-printed"):
        xi0, beta = tube_coefficients(law, length_m=length, radius_m=radius)
        xi[law] = xi0 / (1 + beta * Q)  # the resistance at this flow
    l_eq = {law: xi_coefficient() * radius**4 / x for law, x in xi.items()}
    np.testing.assert_allclose(l_eq["poiseuille"], length, rtol=1e-12)
    # D sum(K) / f_D from the five K-values at this Reynolds number
    re = reynolds_number(q, radius)
    minor = 2 * radius * PAPER_MINOR_LOSSES.coefficients(radius, re).sum(axis=-1) * re / 64
    np.testing.assert_allclose(l_eq["minor-loss"] - length, minor, rtol=1e-10)
    np.testing.assert_allclose(l_eq["minor-loss-printed"] - length, 0.5 * minor, rtol=1e-10)
    assert losses_for_law("minor-loss") is PAPER_MINOR_LOSSES
    assert losses_for_law("poiseuille") is None and losses_for_law("xi") is None
    # the inverse used to recover lengths
    printed = losses_for_law("minor-loss-printed")
    np.testing.assert_allclose(length_for_xi(xi["minor-loss-printed"], radius, q, losses=printed), length,
                               rtol=1e-10)
