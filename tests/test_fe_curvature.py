"""Pratt circle fit: exact arcs of both signs, a straight line, tiny curvature, a
full circle, and noise."""

import numpy as np
import pytest

from actuator_fe.curvature import fit_circle_curvature


def _arc(radius, angle, n=25, sign=1.0):
    """An arc that starts at the origin along +x and bends towards -z (sign > 0)."""
    th = np.linspace(0.0, angle, n)
    return radius * np.sin(th), -sign * radius * (1 - np.cos(th))


@pytest.mark.parametrize("radius", [1e-3, 0.03, 2.0, 1e4])
@pytest.mark.parametrize("angle", [0.05, 1.0, np.pi, 1.99 * np.pi])
def test_exact_arcs(radius, angle):
    x, z = _arc(radius, angle)
    assert fit_circle_curvature(x, z) == pytest.approx(1.0 / radius, rel=1e-7)
    assert fit_circle_curvature(x, -z) == pytest.approx(-1.0 / radius, rel=1e-7)


def test_straight_line_and_translation_invariance():
    x = np.linspace(0.0, 0.075, 30)
    assert fit_circle_curvature(x, np.zeros_like(x)) == pytest.approx(0.0, abs=1e-9)
    assert fit_circle_curvature(x + 5.0, 0.3 * x + 2.0) == pytest.approx(0.0, abs=1e-9)
    x, z = _arc(0.03, 1.0)
    c, s = np.cos(0.4), np.sin(0.4)
    assert fit_circle_curvature(c * x - s * z + 1.0, s * x + c * z - 2.0) == pytest.approx(1 / 0.03, rel=1e-8)


def test_noisy_arc():
    rng = np.random.default_rng(0)
    x, z = _arc(0.05, 2.0, n=200)
    k = fit_circle_curvature(x + 1e-5 * rng.standard_normal(x.size), z + 1e-5 * rng.standard_normal(x.size))
    assert k == pytest.approx(20.0, rel=1e-2)


def test_bad_input():
    with pytest.raises(ValueError):
        fit_circle_curvature(np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError):
        fit_circle_curvature(np.zeros(5), np.zeros(5))
