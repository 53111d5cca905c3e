"""The look-ahead planner: time budget, valid straight legs, joint information, fallbacks."""

import time

import numpy as np
import pytest
from planner_support import DenseGP, TableModel, assert_valid_path, small_grid

from auvsampler.planner import PlannerConfig, PlannerState, build_planner
from auvsampler.planner.paths import path_length_m

GRID = small_grid()
NOTHING = np.zeros(GRID.shape, bool)


class SlowModel(TableModel):
    """Path gains take 2 ms each, as a large GP might."""

    def path_variance_reduction(self, cells, noise_var_c2):
        time.sleep(0.002)
        return super().path_variance_reduction(cells, noise_var_c2)


def lookahead(model, start=(0, 0), visited=NOTHING, grid=GRID, distance_left_m=None, **cfg):
    planner = build_planner(PlannerConfig(planner="lookahead", **cfg), grid, 0, 1)
    state = PlannerState(start, model, visited, 0, distance_left_m=distance_left_m)
    return planner, planner.decide(state)


@pytest.mark.parametrize("budget_s", [0.03, 0.1])
def test_time_budget_is_respected_and_the_answer_is_valid(budget_s):
    rng = np.random.default_rng(1)
    model = SlowModel(GRID, 7.0, 0.05 + 0.15 * rng.random(GRID.shape))
    planner, d = lookahead(model, start=(4, 4), time_budget_s=budget_s, beam_width=20)
    assert d.stop_reason is None
    assert d.planning_time_s < budget_s + 0.05  # unbounded: 1600 plans, 3.7 s
    assert 0 < planner.last_evaluations < 2 + budget_s / 0.002
    assert_valid_path(GRID, (4, 4), d.path)
    assert d.waypoint == d.path[0] and d.target == d.path[-1]


def test_zero_time_budget_falls_back_to_the_greedy_choice():
    model = TableModel(GRID, 7.0, 0.2)
    _, d = lookahead(model, time_budget_s=0.0)
    assert d.stop_reason is None
    assert any("greedy" in n for n in d.notes)


def test_plans_are_chains_of_straight_legs_within_the_horizon():
    gp = DenseGP(GRID, 7.0, range_m=1500.0)
    _, d = lookahead(gp, start=(0, 0), horizon_cells=6, max_leg_cells=3)
    assert_valid_path(GRID, (0, 0), d.path)
    steps = [(b[0] - a[0], b[1] - a[1]) for a, b in zip([(0, 0), *d.path[:-1]], d.path,
                                                         strict=True)]
    legs = [1]
    for prev, cur in zip(steps, steps[1:], strict=False):
        if cur == prev:
            legs[-1] += 1
        else:
            legs.append(1)
    assert all(n <= 3 for n in legs)
    length_m = path_length_m((0, 0), d.path, 200.0)
    assert 6 * 200.0 <= length_m < 6 * 200.0 + 3 * 283.0


def test_joint_variance_reduction_heads_into_the_unknown():
    gp = DenseGP(GRID, 7.0, range_m=1500.0)
    visited = np.zeros(GRID.shape, bool)
    for ix in range(5):
        for iy in range(8):
            gp.observe((ix, iy), 7.0)
            visited[ix, iy] = True
    _, d = lookahead(gp, start=(4, 4), visited=visited, horizon_cells=4, max_leg_cells=4)
    assert d.waypoint[0] == 5
    assert all(c[0] >= 5 for c in d.path)


def test_distance_normalised_plans_prefer_straight_lines_over_zigzags():
    model = TableModel(GRID, 7.0, 0.2)  # every cell worth the same
    _, d = lookahead(model, start=(0, 3), horizon_cells=6, max_leg_cells=6)
    diagonal = sum(1 for a, b in zip([(0, 3), *d.path[:-1]], d.path, strict=True)
                   if a[0] != b[0] and a[1] != b[1])
    assert diagonal == 0


def test_value_objectives_use_the_path_sum():
    mean = np.full(GRID.shape, 7.0)
    mean[3, 0:6] = 8.0  # a warm line north along ix = 3
    model = TableModel(GRID, mean, 0.2)
    _, d = lookahead(model, start=(3, 0), objective="max_temperature", horizon_cells=5,
                     max_leg_cells=5)
    assert d.path[:5] == [(3, 1), (3, 2), (3, 3), (3, 4), (3, 5)]


def test_boxed_in_vehicle_falls_back_and_carries_on():
    model = TableModel(GRID, 7.0, 0.2)
    visited = np.zeros(GRID.shape, bool)
    visited[3:6, 2:5] = True  # the vehicle at (4, 3) has sampled everything around it
    _, d = lookahead(model, start=(4, 3), visited=visited)
    assert d.stop_reason is None
    assert not visited[d.target]
    assert_valid_path(GRID, (4, 3), d.path)


def test_budget_limits_the_plan():
    model = TableModel(GRID, 7.0, 0.2)
    _, d = lookahead(model, start=(0, 0), horizon_cells=8)
    assert len(d.path) >= 8
    _, d = lookahead(model, start=(0, 0), horizon_cells=8, distance_left_m=650.0)
    assert d.stop_reason is None
    assert len(d.path) <= 3


def test_first_leg_waypoint():
    mean = np.full(GRID.shape, 7.0)
    mean[0, 1:5] = 8.0
    mean[1:5, 4] = 8.0
    model = TableModel(GRID, mean, 0.2)
    _, d = lookahead(model, start=(0, 0), objective="max_temperature", step_cells=0,
                     horizon_cells=8, max_leg_cells=4)
    assert d.path[:8] == [(0, 1), (0, 2), (0, 3), (0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]
    assert d.waypoint == (0, 4)


def test_mix_of_information_and_measured_values_follows_the_warm_line():
    mean = np.full(GRID.shape, 7.0)
    mean[4, 0:4] = 8.0  # warm cells south of the vehicle
    model = TableModel(GRID, mean, 0.2)  # every cell removes the same variance
    mix = {"variance_reduction": 1.0, "max_temperature": 1.0}
    _, d = lookahead(model, start=(4, 4), objective="mix", mix=mix, horizon_cells=4,
                     max_leg_cells=4)
    assert d.path[:4] == [(4, 3), (4, 2), (4, 1), (4, 0)]
    _, d = lookahead(model, start=(4, 4), objective="variance_reduction", horizon_cells=4,
                     max_leg_cells=4)
    assert len(d.path) == 4 and all(a[0] == b[0] or a[1] == b[1]
                                    for a, b in zip([(4, 4), *d.path[:-1]], d.path, strict=True))


@pytest.mark.parametrize("objective", [{"objective": "variance_reduction"},
                                       {"objective": "sd_reduction"},
                                       {"objective": "mix", "mix": {"variance_reduction": 1.0,
                                                                    "max_abs_gradient": 0.5}}],
                         ids=["variance", "sd", "mix"])
def test_legs_scored_at_every_length_at_once_give_the_plan_scored_path_by_path(
        objective, monkeypatch):
    from auvsampler.gp import GridGP, Matern32Kernel
    from auvsampler.model import Observation
    from auvsampler.planner import objectives

    grid = small_grid(14, 12)
    gp = GridGP(grid, 7.0, Matern32Kernel(0.02, 1500.0))
    rng = np.random.default_rng(3)
    visited = np.zeros(grid.shape, bool)
    for k, (ix, iy) in enumerate(rng.integers(0, 12, size=(20, 2))):
        gp.assimilate([Observation((int(ix), int(iy)), 7.0 + rng.normal(0, 0.1), 2.5e-5,
                                   f"o{k}", 0.0)])
        visited[ix, iy] = True
    calls = []
    shared = objectives.shared_prefixes
    monkeypatch.setattr(objectives, "shared_prefixes",
                        lambda model, kind: calls.append(kind) or shared(model, kind))
    starts = [(0, 0), (7, 6), (13, 11)]
    # a time budget that never cuts a search short: both score every plan
    together = [lookahead(gp, s, visited, grid, time_budget_s=60.0, max_evaluations=400,
                          **objective)[1] for s in starts]
    assert calls  # the shared scoring was offered and used
    monkeypatch.setattr(objectives, "shared_prefixes", lambda model, kind: None)
    alone = [lookahead(gp, s, visited, grid, time_budget_s=60.0, max_evaluations=400,
                       **objective)[1] for s in starts]
    for a, b in zip(together, alone, strict=True):
        assert a.path == b.path and a.target == b.target
        assert a.score == b.score  # the score reported is the chosen plan's, scored alone
