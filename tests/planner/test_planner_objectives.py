"""Each objective on a 10 x 8 grid with a known answer, scored and through the greedy planner."""

import math

import numpy as np
import pytest
from planner_support import DenseGP, TableModel, small_grid
from scipy.stats import norm

from auvsampler.planner import PlannerConfig, PlannerState, build_planner, make_objective

GRID = small_grid()
NOTHING = np.zeros(GRID.shape, bool)


def greedy_target(model, visited=NOTHING, start=(0, 0), **cfg):
    planner = build_planner(PlannerConfig(planner="greedy", **cfg), GRID, 0, 1)
    decision = planner.decide(PlannerState(start, model, visited, 0))
    assert decision.stop_reason is None
    return decision.target


def ramp_model():
    """Mean rises westwards (with ix) by 0.01 C per cell, highest at ix = 9."""
    ix, iy = np.indices(GRID.shape)
    return TableModel(GRID, 7.0 + 0.01 * ix + 0.001 * iy)


def test_max_and_min_temperature():
    model = ramp_model()
    assert greedy_target(model, objective="max_temperature") == (9, 7)
    assert greedy_target(model, objective="min_temperature", start=(9, 7)) == (0, 0)


def test_min_objectives_negate():
    model = ramp_model()
    hi = make_objective("max_temperature").score_grid(model, NOTHING)
    lo = make_objective("min_temperature").score_grid(model, NOTHING)
    np.testing.assert_allclose(lo, -hi)


def test_abs_gradient_peaks_beside_a_step():
    mean = np.full(GRID.shape, 7.0)
    mean[6:, :] = 8.0  # a front between ix = 5 and ix = 6
    scores = make_objective("max_abs_gradient").score_grid(TableModel(GRID, mean), NOTHING)
    np.testing.assert_allclose(scores[5], 0.5 / 200.0)
    np.testing.assert_allclose(scores[6], 0.5 / 200.0)
    np.testing.assert_allclose(scores[0], 0.0)
    # two tied columns: the nearer one to the vehicle wins
    assert greedy_target(TableModel(GRID, mean), objective="max_abs_gradient", start=(0, 3))[0] == 5


def test_signed_gradient_along_a_bearing():
    model = ramp_model()  # warms westwards: 0.01 C per 200 m
    east = make_objective("max_gradient", gradient_bearing_deg=90.0).score_grid(model, NOTHING)
    west = make_objective("max_gradient", gradient_bearing_deg=270.0).score_grid(model, NOTHING)
    north = make_objective("max_gradient", gradient_bearing_deg=0.0).score_grid(model, NOTHING)
    np.testing.assert_allclose(east, -0.01 / 200.0)
    np.testing.assert_allclose(west, 0.01 / 200.0)
    np.testing.assert_allclose(north, 0.001 / 200.0)
    low = make_objective("min_gradient", gradient_bearing_deg=270.0).score_grid(model, NOTHING)
    np.testing.assert_allclose(low, -west)


def test_signed_gradient_picks_the_steepest_warming():
    mean = np.full(GRID.shape, 7.0)
    mean[4, 3] = 9.0  # a warm spike: warming northwards just south of it, cooling north of it
    model = TableModel(GRID, mean)
    assert greedy_target(model, objective="max_gradient", gradient_bearing_deg=0.0) == (4, 2)
    assert greedy_target(model, objective="min_gradient", gradient_bearing_deg=0.0) == (4, 4)


def test_variance_reduction_seeks_the_least_known_cell():
    sd = np.full(GRID.shape, 0.05)
    sd[7, 2] = 0.2
    assert greedy_target(TableModel(GRID, 7.0, sd), objective="variance_reduction") == (7, 2)


def test_variance_reduction_of_a_gp_avoids_observed_corners():
    gp = DenseGP(GRID, 7.0, range_m=1500.0)
    for cell in [(0, 0), (9, 0), (0, 7), (9, 7), (0, 3), (9, 4), (4, 0), (5, 7)]:
        gp.observe(cell, 7.0)
    target = greedy_target(gp, objective="variance_reduction", start=(0, 0))
    assert 2 <= target[0] <= 7 and 2 <= target[1] <= 5


def test_ucb_trades_mean_for_sd():
    mean = np.full(GRID.shape, 7.0)
    mean[2, 2] = 7.3
    sd = np.full(GRID.shape, 0.01)
    sd[8, 6] = 0.2
    model = TableModel(GRID, mean, sd)
    assert greedy_target(model, objective="ucb", kappa=1.0) == (2, 2)  # 7.31 vs 7.2
    assert greedy_target(model, objective="ucb", kappa=2.0) == (8, 6)  # 7.32 vs 7.4
    scores = make_objective("ucb", kappa=2.0).score_grid(model, NOTHING)
    np.testing.assert_allclose(scores, mean + 2.0 * sd)
    cold = make_objective("ucb", kappa=2.0, value_seek="min").score_grid(model, NOTHING)
    np.testing.assert_allclose(cold, -mean + 2.0 * sd)


def test_expected_improvement_matches_the_closed_form():
    rng = np.random.default_rng(3)
    mean = 7.0 + 0.1 * rng.standard_normal(GRID.shape)
    sd = 0.02 + 0.1 * rng.random(GRID.shape)
    visited = np.zeros(GRID.shape, bool)
    visited[:3, :3] = True
    model = TableModel(GRID, mean, sd)
    scores = make_objective("expected_improvement", ei_xi_c=0.01).score_grid(model, visited)
    best = mean[visited].max()
    z = (mean - best - 0.01) / sd
    expected = (mean - best - 0.01) * norm.cdf(z) + sd * norm.pdf(z)
    np.testing.assert_allclose(scores, expected, rtol=1e-10, atol=1e-14)
    assert (scores >= 0).all()


def test_expected_improvement_prefers_uncertain_hot_cells():
    mean = np.full(GRID.shape, 7.0)
    mean[6, 6] = 7.1
    sd = np.full(GRID.shape, 0.001)
    sd[3, 6] = 0.3  # mean 7.0 but very uncertain: EI ~ 0.3 * phi(-0.33) ~ 0.11 > 0.1
    visited = np.zeros(GRID.shape, bool)
    visited[0, 0] = True
    model = TableModel(GRID, mean, sd)
    assert greedy_target(model, visited, objective="expected_improvement") == (3, 6)
    sd[3, 6] = 0.1
    assert greedy_target(TableModel(GRID, mean, sd), visited,
                         objective="expected_improvement") == (6, 6)


def test_expected_improvement_with_zero_sd_is_the_plain_improvement():
    mean = np.full(GRID.shape, 7.0)
    mean[5, 5] = 7.4
    visited = np.zeros(GRID.shape, bool)
    visited[0, 0] = True
    model = TableModel(GRID, mean, 0.0)
    scores = make_objective("expected_improvement").score_grid(model, visited)
    assert scores[5, 5] == pytest.approx(0.4)
    assert scores[0, 1] == 0.0


def test_mix_rescales_each_term():
    mean = np.full(GRID.shape, 7.0)
    mean[1, 6] = 7.5
    sd = np.full(GRID.shape, 0.05)
    sd[8, 1] = 0.2
    model = TableModel(GRID, mean, sd)
    both = {"max_temperature": 1.0, "variance_reduction": 1.0}
    scores = make_objective("mix", mix=both).score_grid(model, NOTHING)
    assert scores[1, 6] == pytest.approx(1.0) and scores[8, 1] == pytest.approx(1.0)
    assert scores[0, 0] == pytest.approx(0.0)
    warm = {"max_temperature": 1.0, "variance_reduction": 0.5}
    assert greedy_target(model, objective="mix", mix=warm) == (1, 6)
    cool = {"max_temperature": 0.5, "variance_reduction": 1.0}
    assert greedy_target(model, objective="mix", mix=cool) == (8, 1)


def test_path_gain_is_joint_for_variance_reduction_and_additive_otherwise():
    gp = DenseGP(GRID, 7.0, range_m=3000.0)
    candidates = np.ones(GRID.shape, bool)
    field = make_objective("variance_reduction").evaluate(gp, NOTHING)
    gain = field.path_gain(candidates)
    single = field.scores[4, 4]
    pair = gain([(4, 4), (4, 5)])
    assert single < pair < field.scores[4, 4] + field.scores[4, 5]  # correlated cells overlap
    assert gain([]) == 0.0
    assert gain.scale == pytest.approx(np.nanmax(field.scores))

    ramp = ramp_model()
    field = make_objective("max_temperature").evaluate(ramp, NOTHING)
    gain = field.path_gain(candidates)
    assert gain([(0, 0)]) == pytest.approx(0.0)  # the coldest candidate is the floor
    assert gain([(1, 0), (2, 0), (2, 0)]) == pytest.approx(0.01 + 0.02)
    assert math.isclose(gain.scale, 0.09 + 0.007)


def test_land_cells_are_never_scored():
    land = np.zeros(GRID.shape, bool)
    land[9, :] = True
    grid = small_grid(land=land)
    ix, _ = np.indices(grid.shape)
    model = TableModel(grid, 7.0 + 0.1 * ix)
    for name in ("max_temperature", "ucb", "expected_improvement", "variance_reduction"):
        scores = make_objective(name).score_grid(model, NOTHING)
        assert np.isnan(scores[9]).all(), name
    planner = build_planner(PlannerConfig(planner="greedy", objective="max_temperature"), grid,
                            0, 1)
    assert planner.decide(PlannerState((0, 0), model, NOTHING, 0)).target[0] == 8
