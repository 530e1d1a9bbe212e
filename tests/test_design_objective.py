"""The objective against hand-computed values on synthetic responses."""

import numpy as np
import pytest

from design.objective import TAU_WEIGHT, objective, refine_peaks, time_above


def _stack(*curves):
    """Curves (n_T,) -> K shape (1, n_T, n_act)."""
    return np.stack(curves, axis=-1)[None]


def test_triangle_hand_computed():
    # K = max(0, 1 - 10 |T - 0.5|): peak 1 at 0.5; the threshold is 0.05 K* = 0.06, so
    # K is above it for |T - 0.5| < 0.094.
    T = np.linspace(0, 1, 101)
    K = _stack(np.maximum(0.0, 1 - 10 * np.abs(T - 0.5)))
    out = objective(T, K, [1.2], [0.4])
    assert out.K_max[0, 0] == pytest.approx(1.0, abs=1e-12)
    assert out.T_at_max[0, 0] == pytest.approx(0.5, abs=1e-12)
    assert out.dK[0, 0] == pytest.approx(0.2)
    assert out.dT[0, 0] == pytest.approx(-0.1)
    assert out.d[0, 0] == pytest.approx(np.sqrt(0.05))
    assert out.tau[0, 0] == pytest.approx(0.188, abs=1e-12)
    assert out.Z[0] == pytest.approx(np.sqrt(0.05) + TAU_WEIGHT * 0.188)


def test_threshold_crossing_between_grid_points():
    # A ramp crossing 0.05 * K* = 0.06 between grid nodes: linear interpolation is exact.
    T = np.linspace(0, 1, 11)
    K = _stack(2.0 * T)                       # crosses 0.06 at T = 0.03
    tau = time_above(T, K, 0.06)
    assert tau[0, 0] == pytest.approx(0.97, abs=1e-12)
    # Never above, always above.
    assert time_above(T, _stack(np.zeros(11)), 0.05)[0, 0] == 0.0
    assert time_above(T, _stack(np.ones(11)), 0.05)[0, 0] == pytest.approx(1.0)


def test_smooth_peak_refined_below_grid_spacing():
    # A Gaussian bump off the grid: the parabola gets max and argmax to << h = 0.01.
    T = np.linspace(0, 1, 101)
    T0, A, s = 0.3337, 0.87, 0.05
    K = _stack(A * np.exp(-0.5 * ((T - T0) / s) ** 2))
    k, t = refine_peaks(T, K)
    assert abs(k[0, 0] - A) < 1e-4 and abs(t[0, 0] - T0) < 1e-3
    grid = T[np.argmax(K[0, :, 0])]
    assert abs(grid - T0) > 3e-3              # the grid alone would be off


def test_kink_at_pulse_end_refined():
    # First actuator: rises until the pulse ends at T_input (off-grid), then falls:
    # a corner a parabola would round off. With the kink time known, both sides are
    # extrapolated to it.
    T = np.linspace(0, 1, 201)
    tk = 0.12345
    up = 1 - np.exp(-T / 0.05)
    peak = 1 - np.exp(-tk / 0.05)
    K1 = np.where(T <= tk, up, peak * np.exp(-(T - tk) / 0.1))
    K = _stack(K1)
    k_plain, t_plain = refine_peaks(T, K)
    k, t = refine_peaks(T, K, kinks=np.array([tk]))
    assert abs(k[0, 0] - peak) < 1e-4 and t[0, 0] == pytest.approx(tk)
    assert abs(k_plain[0, 0] - peak) > 10 * abs(k[0, 0] - peak)


def test_vectorised_over_population_and_nan_ignored():
    T = np.linspace(0, 1, 101)
    a = np.maximum(0.0, 1 - 10 * np.abs(T - 0.5))
    b = np.maximum(0.0, 0.5 - 5 * np.abs(T - 0.2))
    K = np.stack([np.stack([a, b], -1), np.stack([b, a], -1)])      # (2, n_T, 2)
    out = objective(T, K, [1.0, 0.5], [0.5, 0.2])
    assert out.Z.shape == (2,) and out.d.shape == (2, 2)
    assert out.d[0] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert out.Z[1] > out.Z[0]
    K[1, 60:, 0] = np.nan                       # a failed tail is ignored, not propagated
    assert np.isfinite(objective(T, K, [1.0, 0.5], [0.5, 0.2]).Z).all()


def test_peak_at_horizon_end_not_extrapolated():
    T = np.linspace(0, 1, 51)
    K = _stack(T)
    k, t = refine_peaks(T, K)
    assert k[0, 0] == pytest.approx(1.0) and t[0, 0] == pytest.approx(1.0)
