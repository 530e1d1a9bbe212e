"""Unit-cube maps and bounded sampling."""

import numpy as np
import pytest

from design.optimiser import OptimiserSettings, minimise, sample_in_bounds
from design.scaling import XI_BOUNDS, Block, DesignSpace, ScalingError, VariableMap


@pytest.mark.parametrize("kind", ["linear", "log"])
def test_map_round_trip(kind):
    m = VariableMap(lower=XI_BOUNDS[0], upper=XI_BOUNDS[1], kind=kind)
    u = np.linspace(0, 1, 37)
    assert np.allclose(m.to_unit(m.from_unit(u)), u, atol=1e-12)
    assert m.from_unit(0.0) == pytest.approx(XI_BOUNDS[0])
    assert m.from_unit(1.0) == pytest.approx(XI_BOUNDS[1])


def test_paper_linear_map_matches_eq_s58():
    m = VariableMap(lower=31.4, upper=62863.0)
    assert m.to_unit(628.6) == pytest.approx((628.6 - 31.4) / (62863 - 31.4))


def test_space_round_trip_and_labels():
    space = DesignSpace(blocks=(
        Block(name="xi", size=4, map=VariableMap(lower=31.4, upper=62863.0, kind="log")),
        Block(name="P_input", size=1, map=VariableMap(lower=0.0, upper=25.0)),
        Block(name="T_input", size=1, map=VariableMap(lower=0.0, upper=0.25))))
    assert space.n_var == 6
    assert space.labels == ["xi_1", "xi_2", "xi_3", "xi_4", "P_input", "T_input"]
    U = np.random.default_rng(0).uniform(size=(5, 6))
    assert np.allclose(space.to_unit(space.from_unit(U)), U)


def test_bad_maps_rejected():
    with pytest.raises(ScalingError):
        VariableMap(lower=0.0, upper=1.0, kind="log")
    with pytest.raises(ScalingError):
        VariableMap(lower=2.0, upper=1.0)


def test_rejection_resampling_never_out_of_bounds():
    rng = np.random.default_rng(1)
    # A wide distribution centred outside the cube: most draws are rejected, some rows
    # exhaust the cap and must be clipped.
    X, resampled, clipped = sample_in_bounds(lambda k: rng.normal(1.2, 1.0, size=(k, 6)), 200, 5)
    assert X.shape == (200, 6)
    assert np.all((X >= 0) & (X <= 1))
    assert resampled > 0 and clipped > 0


def test_cma_candidates_stay_in_bounds():
    seen = []

    def fun(X):
        seen.append(X.copy())
        return np.sum((X - 0.95) ** 2, axis=1)     # optimum near the boundary

    minimise(fun, 5, OptimiserSettings(seed=4, population=12, max_generations=15))
    allX = np.concatenate(seen)
    assert np.all((allX >= 0) & (allX <= 1))


def test_seed_reproducible_and_global_rng_untouched():
    state = np.random.get_state()[1].copy()
    f = lambda X: np.sum((X - 0.3) ** 2, axis=1)
    a = minimise(f, 4, OptimiserSettings(seed=7, population=10, max_generations=20))
    b = minimise(f, 4, OptimiserSettings(seed=7, population=10, max_generations=20))
    c = minimise(f, 4, OptimiserSettings(seed=8, population=10, max_generations=20))
    assert np.array_equal(a.x, b.x) and a.Z == b.Z
    assert not np.array_equal(a.x, c.x)
    assert np.array_equal(np.random.get_state()[1], state)


def test_budget_running_out_while_improving_is_flagged():
    f = lambda X: np.sum((X - 0.3) ** 2, axis=1)
    short = minimise(f, 4, OptimiserSettings(seed=7, population=10, max_generations=6))
    assert short.stop_reason == "max_generations" and short.still_improving
    h = short.history.best_so_far
    assert short.recent_gain == pytest.approx(h[0] - h[-1]) and short.recent_gain > 0
    done = minimise(f, 4, OptimiserSettings(seed=7, population=10, max_generations=400))
    assert done.stop_reason != "max_generations" and not done.still_improving


def test_diagonal_phase_reaches_pycma():
    f = lambda X: np.sum((X - 0.3) ** 2 * np.arange(1, 7), axis=1)
    state = np.random.get_state()[1].copy()
    full = minimise(f, 6, OptimiserSettings(seed=7, population=10, max_generations=30))
    diag = minimise(f, 6, OptimiserSettings(seed=7, population=10, max_generations=30, diagonal_generations=10))
    same = minimise(f, 6, OptimiserSettings(seed=7, population=10, max_generations=30, diagonal_generations=10))
    assert not np.array_equal(full.history.mean, diag.history.mean)   # the option took effect
    assert np.array_equal(diag.history.mean, same.history.mean)       # and stays reproducible
    assert np.array_equal(np.random.get_state()[1], state)            # past the phase's end too
    for bad in (-1, 1):
        with pytest.raises(ValueError, match="diagonal_generations"):
            OptimiserSettings(diagonal_generations=bad)


def test_progress_reports_the_search_width_as_well_as_sigma():
    # the progress line's max std is the largest of pycma's stds of that generation (the
    # search's width in the cube, which sigma alone is not: README.md, design stage)
    seen = []
    r = minimise(lambda X: X.sum(axis=1), 4, OptimiserSettings(seed=2, population=12, max_generations=60),
                 progress=lambda g, z, s, m: seen.append((g, z, s, m)))
    g, z, sigma, width = (np.array(v) for v in zip(*seen))
    assert np.array_equal(g, np.arange(1, r.generations + 1))
    assert np.allclose(z, r.history.best_so_far) and np.allclose(sigma, r.history.sigma)
    assert np.allclose(width, r.history.std.max(axis=1))
    assert not np.allclose(width, sigma)  # a quantity of its own, not sigma again
