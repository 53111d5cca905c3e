"""Lawnmower routes: the finest line spacing whose whole route fits the distance budget."""

from __future__ import annotations

import pytest

from auvsampler.grid import MissionGrid
from auvsampler.mission.lawnmower import lawnmower_route, route_length_m

GRID = MissionGrid(63.47, 7.52, 50, 50, 200.0)
BUDGET_13H_M = 1.6 * 13 * 3600


@pytest.mark.parametrize("budget_m", [20_000.0, 40_000.0, BUDGET_13H_M])
@pytest.mark.parametrize(("start", "rows"), [((0, 0), (0, 24)), ((0, 49), (25, 49)),
                                             ((2, 47), (25, 49))])
def test_route_fits_the_budget_and_no_finer_pattern_would(start, rows, budget_m):
    route = lawnmower_route(GRID, start, rows, budget_m)
    length = route_length_m(start, route, GRID.cell_size_m)
    assert length <= budget_m
    columns = sorted({c[0] for c in route})
    assert columns[0] == 0 and columns[-1] == GRID.nx - 1
    assert all(c[1] in rows for c in route)
    # one line more costs at least a line; what is left of the budget is less than that
    line_m = (rows[1] - rows[0]) * GRID.cell_size_m
    assert budget_m - length < line_m + GRID.nx * GRID.cell_size_m / len(columns)


def test_the_two_halves_of_the_default_fleet_get_the_same_pattern():
    south = lawnmower_route(GRID, (0, 0), (0, 24), BUDGET_13H_M)
    north = lawnmower_route(GRID, (0, 49), (25, 49), BUDGET_13H_M)
    assert [c[0] for c in south] == [c[0] for c in north]
    for start, route in (((0, 0), south), ((0, 49), north)):
        assert route_length_m(start, route, GRID.cell_size_m) > 0.95 * BUDGET_13H_M


def test_rows_outside_the_grid_are_refused():
    with pytest.raises(ValueError, match="outside the grid"):
        lawnmower_route(GRID, (0, 0), (0, 50), BUDGET_13H_M)
