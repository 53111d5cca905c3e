"""The adaptive sweep and transect planners, and the choice of the line direction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvsampler.gp import GridGP, Matern32Kernel
from auvsampler.grid import Cell, MissionGrid
from auvsampler.model import Observation
from auvsampler.planner import PlannerConfig, PlannerState, build_planner
from auvsampler.planner.orientation import choose_line_axis, line_axis_errors
from auvsampler.planner.paths import path_length_m


def grid_of(nx: int, ny: int, land: np.ndarray | None = None) -> MissionGrid:
    return MissionGrid(63.45, 7.5, nx, ny, 200.0, land)


def leg_cells(a: Cell, b: Cell) -> list[Cell]:
    """Cells of the straight leg from a (exclusive) to b (inclusive), on the 8-neighbour grid."""
    n = max(abs(b[0] - a[0]), abs(b[1] - a[1]))
    return [(a[0] + round(k * (b[0] - a[0]) / n), a[1] + round(k * (b[1] - a[1]) / n))
            for k in range(1, n + 1)]


def drive(planner, grid: MissionGrid, start: Cell, budget_m: float, max_decisions: int = 500
          ) -> tuple[list[Cell], float, list]:
    """Drive a planner's waypoints, observing every cell crossed into a GP; returns the
    waypoints, the distance and the decisions."""
    model = GridGP(grid, 7.0, Matern32Kernel(0.01, 2000.0))
    visited = np.zeros(grid.shape, bool)
    visited[start] = True
    cell, used, waypoints, decisions = start, 0.0, [], []
    for k in range(max_decisions):
        d = planner.decide(PlannerState(cell, model, visited.copy(), k,
                                        distance_left_m=budget_m - used))
        decisions.append(d)
        if d.waypoint is None:
            break
        cells = leg_cells(cell, d.waypoint)
        used += path_length_m(cell, cells, grid.cell_size_m)
        model.assimilate([Observation(c, 7.0, 1e-4, f"s{k}/{j}", float(k))
                          for j, c in enumerate(cells) if grid.is_ocean(c)])
        for c in cells:
            visited[c] = True
        cell = d.waypoint
        waypoints.append(cell)
    return waypoints, used, decisions


def sweep_config(**kw) -> PlannerConfig:
    return PlannerConfig(planner="sweep", spacing_exponent=0.0, step_cells=0, **kw)


def test_even_sweep_spreads_lines_evenly_and_spends_the_budget():
    grid = grid_of(30, 12)
    budget = 30 * 200.0 + 8 * 11 * 200.0  # the width once plus eight lines of 11 cells
    planner = build_planner(sweep_config(), grid, 0, 1)
    waypoints, used, decisions = drive(planner, grid, (0, 0), budget)
    assert used == pytest.approx(budget, abs=200.0 * math.sqrt(2))
    lines = sorted({c[0] for a, c in zip([(0, 0), *waypoints], waypoints, strict=False)
                    if a[0] == c[0] and a[1] != c[1]})
    gaps = np.diff(lines[:-1])  # the last line takes what is left of the budget
    assert len(lines) >= 8 and gaps.max() - gaps.min() <= 1   # even spacing
    assert lines == sorted(lines) and lines[0] == 0           # swept from the start side
    assert decisions[-1].stop_reason is not None


def test_sweep_drives_around_land_and_does_not_stop_early():
    land = np.zeros((30, 20), bool)
    land[10:16, 5:14] = True  # an island across several lines
    grid = grid_of(30, 20, land)
    budget = 40_000.0
    planner = build_planner(sweep_config(), grid, 0, 1)
    waypoints, used, _ = drive(planner, grid, (0, 0), budget)
    assert used >= 0.95 * budget
    assert not any(land[c] for c in waypoints)
    assert len(set(waypoints)) > 10


def test_two_passes_drive_every_other_line_first_then_the_gaps_on_the_way_back():
    grid = grid_of(40, 10)
    budget = 2 * 40 * 200.0 + 14 * 9 * 200.0
    planner = build_planner(sweep_config(sweep_passes=2), grid, 0, 1)
    waypoints, used, _ = drive(planner, grid, (0, 0), budget)
    columns = [c[0] for a, c in zip([(0, 0), *waypoints], waypoints, strict=False)
               if a[0] == c[0] and a[1] != c[1]]
    turn = int(np.argmax(columns))
    first, second = columns[:turn + 1], columns[turn + 1:]
    assert first == sorted(first) and second == sorted(second, reverse=True)
    assert len(second) >= 3
    # the second pass fills the gaps: each of its lines lies between two first-pass lines
    for ln in second:
        assert ln not in first and min(first) < ln < max(first) or ln > max(first)


def test_line_direction_follows_the_way_the_model_varies():
    grid = grid_of(50, 25)
    region = np.ones(grid.shape, bool)
    ix, iy = np.indices(grid.shape)
    # a front whose position moves between the steps: east-west in one, north-south in other
    moving_in_x = np.stack([np.tanh((ix - 20 - 3 * k) / 3.0) for k in range(3)])
    moving_in_y = np.stack([np.tanh((iy - 10 - 3 * k) / 3.0) for k in range(3)])
    budget = 75_000.0
    assert choose_line_axis(grid, region, moving_in_x, budget) == "ew"
    assert choose_line_axis(grid, region, moving_in_y, budget) == "ns"
    errors = line_axis_errors(grid, region, moving_in_x, budget)
    assert errors["ew"] < errors["ns"]
    assert choose_line_axis(grid, region, None, budget) == "ns"  # nothing to judge by


def test_line_direction_over_a_volume_pools_every_layer():
    grid = MissionGrid(63.45, 7.5, 50, 25, 200.0, depths_m=(0.5, 10.0, 30.0))
    region = np.ones(grid.shape, bool)
    ix, iy = np.indices(grid.shape)
    calm = np.zeros((3, *grid.shape))
    # the surface varies a little one way, the two layers below much more the other way
    steps = np.stack([np.stack([0.01 * np.tanh((iy - 10 - 3 * k) / 3.0),
                                np.tanh((ix - 20 - 3 * k) / 3.0),
                                np.tanh((ix - 20 - 3 * k) / 3.0)]) for k in range(3)])
    budget = 75_000.0
    assert choose_line_axis(grid, region, steps, budget) == "ew"
    assert choose_line_axis(grid, region, steps[:, :1], budget) == "ns"  # a layer short: none
    assert line_axis_errors(grid, region, steps[:, :1], budget) == {}
    assert choose_line_axis(grid, region, calm[:, None].repeat(3, axis=1), budget) == "ns"
    # below the bottom a layer's cells are left out of its reconstruction
    layer_land = np.zeros(grid.volume_shape, bool)
    layer_land[1:, :, :] = True
    shallow = grid.with_land(layer_land=layer_land)
    assert choose_line_axis(shallow, region, steps, budget) == "ns"


def test_auto_direction_needs_the_sweep_planner():
    grid = grid_of(10, 10)
    with pytest.raises(ValueError, match="needs planner = 'sweep'"):
        build_planner(PlannerConfig(planner="transects", transect_axis="auto"), grid, 0, 1)
    with pytest.raises(ValueError, match="sweep_passes must be <= 2"):
        PlannerConfig(planner="sweep", sweep_passes=3)


def test_transects_fly_a_pilot_then_keep_going_until_the_budget_is_spent():
    grid = grid_of(30, 12)
    budget = 30_000.0
    planner = build_planner(PlannerConfig(planner="transects", step_cells=0), grid, 0, 1)
    waypoints, used, decisions = drive(planner, grid, (0, 0), budget)
    assert used >= 0.95 * budget
    pilot = [d for d in decisions if "pilot survey line" in d.notes]
    assert pilot and decisions.index(pilot[-1]) < len(decisions) - 3


def _drive_over(planner, grid: MissionGrid, truth_c: np.ndarray, start: Cell, budget_m: float,
                model: GridGP | None = None) -> list[Cell]:
    """Like :func:`drive`, the cells observed at ``truth_c`` into ``model`` (by default a GP
    whose prior is 7 C everywhere)."""
    model = model or GridGP(grid, 7.0, Matern32Kernel(0.01, 2000.0))
    visited = np.zeros(grid.shape, bool)
    visited[start] = True
    cell, used, waypoints = start, 0.0, []
    for k in range(200):
        d = planner.decide(PlannerState(cell, model, visited.copy(), k,
                                        distance_left_m=budget_m - used))
        if d.waypoint is None:
            break
        cells = leg_cells(cell, d.waypoint)
        used += path_length_m(cell, cells, grid.cell_size_m)
        model.assimilate([Observation(c, float(truth_c[c]), 1e-4, f"s{k}/{j}", float(k))
                          for j, c in enumerate(cells) if grid.is_ocean(c)])
        for c in cells:
            visited[c] = True
        cell = d.waypoint
        waypoints.append(cell)
    return waypoints


def test_residual_weight_brings_lines_closer_where_the_forecast_was_found_wrong():
    """The water 0.5 C warmer than the prior in the columns near the launch side: with
    ``residual_weight`` the lines there come closer together than the even sweep's, and the
    budget is still spent; without a measured departure nothing changes."""
    grid = grid_of(30, 12)
    budget = 30 * 200.0 + 5 * 11 * 200.0  # the width once plus five lines: sparse
    warm = np.full(grid.shape, 7.0)
    warm[:8, :] += 0.5
    prior = np.full(grid.shape, 7.0)

    def lines(weight: float, truth: np.ndarray) -> list[int]:
        planner = build_planner(sweep_config(residual_weight=weight), grid, 0, 1,
                                prior_c=prior)
        waypoints = _drive_over(planner, grid, truth, (0, 0), budget)
        return sorted({ix for ix, _ in waypoints})

    even, weighted = lines(0.0, warm), lines(3.0, warm)
    assert len(weighted) >= len(even) - 1
    assert weighted[1] < even[1]  # the second line closer to the warm water just measured
    assert lines(3.0, prior) == lines(0.0, prior)  # the forecast right: an even sweep


def test_surprise_gate_pulls_only_when_the_forecast_is_wrong_beyond_its_spread():
    """``pull_gate = "surprise"``: water 0.5 C warmer than forecast near the launch side, five
    times the forecast's sd of 0.1 C, pulls the lines as the ungated pull does; water 0.1 C
    warmer, within that sd, leaves the even sweep, where the ungated pull still moves them."""
    grid = grid_of(30, 12)
    budget = 30 * 200.0 + 5 * 11 * 200.0
    prior = np.full(grid.shape, 7.0)
    prior_sd = GridGP(grid, prior, Matern32Kernel(0.01, 2000.0)).sd_grid()

    def truth(warmer_c: float) -> np.ndarray:
        t = prior.copy()
        t[:8, :] += warmer_c
        return t

    def lines(water: np.ndarray, **kw) -> list[int]:
        planner = build_planner(sweep_config(**kw), grid, 0, 1, prior_c=prior,
                                prior_sd_c=prior_sd)
        return sorted({ix for ix, _ in _drive_over(planner, grid, water, (0, 0), budget)})

    even = lines(truth(0.5))
    gated = {"residual_weight": 3.0, "pull_gate": "surprise"}
    assert lines(truth(0.5), **gated) == lines(truth(0.5), residual_weight=3.0) != even
    assert lines(truth(0.1), residual_weight=3.0) != lines(truth(0.1))
    assert lines(truth(0.1), **gated) == lines(truth(0.1))
    with pytest.raises(ValueError, match="pull_gate"):
        sweep_config(pull_gate="surprise")  # nothing to gate
    with pytest.raises(ValueError, match="prior mean and sd"):
        build_planner(sweep_config(**gated), grid, 0, 1, prior_c=prior)


def test_a_dense_budget_keeps_the_lines_even_whatever_the_pulls_say():
    """``pull_min_gap_share``: the budget is judged once, at the first decision a pull could
    move a line; where even lines would leave less than that share of the variance between
    them the sweep stays even to the end (and says so), otherwise the pulls act as without it."""
    grid = grid_of(30, 12)
    budget = 30 * 200.0 + 5 * 11 * 200.0
    prior = np.full(grid.shape, 7.0)
    warm = prior.copy()
    warm[:8, :] += 0.5

    def run(**kw) -> tuple[list[int], list[str]]:
        planner = build_planner(sweep_config(**kw), grid, 0, 1, prior_c=prior)
        notes: list[str] = []
        decide = planner.decide

        def noted(state):
            d = decide(state)
            notes.extend(d.notes)
            return d
        planner.decide = noted
        return sorted({ix for ix, _ in _drive_over(planner, grid, warm, (0, 0), budget)}), notes

    even, _ = run()
    pulled, _ = run(residual_weight=3.0)
    assert pulled != even
    assert run(residual_weight=3.0, pull_min_gap_share=0.01)[0] == pulled
    dense, notes = run(residual_weight=3.0, pull_min_gap_share=0.99)
    assert dense == even
    assert sum("lines stay even" in n for n in notes) == 1


def test_surprise_is_the_measured_departure_over_the_forecasts_own_sd():
    grid = grid_of(10, 10)
    prior = np.full(grid.shape, 7.0)
    planner = build_planner(sweep_config(residual_weight=1.0, pull_gate="surprise"), grid, 0,
                            1, prior_c=prior, prior_sd_c=np.full(grid.shape, 0.2))
    model = GridGP(grid, prior, Matern32Kernel(0.04, 2000.0))
    assert math.isnan(planner.surprise(model)) and planner.pull_gate(model) == 0.0
    model.assimilate([Observation((0, 0), 7.3, 1e-4, "a", 0.0),
                      Observation((1, 0), 6.9, 1e-4, "b", 0.0)])
    assert planner.surprise(model) == pytest.approx(math.sqrt((0.09 + 0.01) / 2) / 0.2)
    assert planner.pull_gate(model) == pytest.approx(0.118, abs=1e-3)


def test_hotspot_weight_brings_lines_closer_where_the_map_says_the_water_is_warmest():
    """A forecast with its warmest water in columns 16-21 of 30, the truth as forecast: with
    ``hotspot_weight`` more of the lines fall on that water than the even sweep's, and the
    budget is still spent; a forecast with no warm water sweeps evenly."""
    grid = grid_of(30, 12)
    budget = 30 * 200.0 + 5 * 11 * 200.0
    flat = np.full(grid.shape, 7.0)
    warm = flat.copy()
    warm[16:22, :] += 0.5

    def lines(prior: np.ndarray, **kw) -> list[int]:
        planner = build_planner(sweep_config(**kw), grid, 0, 1, prior_c=prior)
        model = GridGP(grid, prior, Matern32Kernel(0.01, 2000.0))
        waypoints = _drive_over(planner, grid, prior, (0, 0), budget, model)
        return sorted({ix for ix, _ in waypoints})

    even, drawn = lines(warm), lines(warm, hotspot_weight=3.0)
    assert len(drawn) >= len(even) - 1
    on_warm = [sum(16 <= ix < 22 for ix in got) for got in (even, drawn)]
    assert on_warm[1] > on_warm[0]
    assert lines(flat, hotspot_weight=3.0) == lines(flat)


def test_residual_side_warm_follows_only_water_found_warmer_than_forecast():
    """``residual_side = "warm"``: water found 0.5 C warmer near the launch side brings the
    lines closer, as with both sides; water found 0.5 C colder does not (the next line is the
    even sweep's), and with ``"cold"`` it does."""
    grid = grid_of(30, 12)
    budget = 30 * 200.0 + 5 * 11 * 200.0
    prior = np.full(grid.shape, 7.0)
    warm, cold = prior.copy(), prior.copy()
    warm[:8, :] += 0.5
    cold[:8, :] -= 0.5

    def lines(truth: np.ndarray, **kw) -> list[int]:
        planner = build_planner(sweep_config(**kw), grid, 0, 1, prior_c=prior)
        return sorted({ix for ix, _ in _drive_over(planner, grid, truth, (0, 0), budget)})

    even = lines(prior)
    assert lines(warm, residual_weight=3.0, residual_side="warm")[1] < even[1]
    assert lines(cold, residual_weight=3.0, residual_side="warm")[1] == even[1]
    assert lines(cold, residual_weight=3.0, residual_side="cold")[1] < even[1]
    with pytest.raises(ValueError, match="residual_side"):
        sweep_config(residual_weight=1.0, residual_side="hot")
    with pytest.raises(ValueError, match="residual_weight"):
        sweep_config(residual_side="warm")  # the side of a weight that is not there
