"""Lawnmower routes: the finest line spacing whose whole route fits the distance budget."""

from __future__ import annotations

import numpy as np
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


def _with_island_and_pocket() -> MissionGrid:
    """The 50 x 50 grid with an island in the south half, a headland from the east edge and,
    in the south-west corner, a pocket of sea cut off by a wall of land."""
    land = np.zeros((50, 50), bool)
    land[18:27, 6:15] = True  # island
    land[0:8, 30:40] = True  # headland from the east edge (ix counts west from it)
    land[44, 0:6] = True  # wall ...
    land[44:50, 5] = True  # ... closing the pocket ix 45..49, iy 0..4
    return GRID.with_land(land)


def _cells_crossed(a: tuple[int, int], b: tuple[int, int]) -> set[tuple[int, int]]:
    """Every cell the straight leg between two cell centres passes through (sampled at 1/50
    of a cell, both neighbours counted on a border)."""
    steps = 50 * max(abs(b[0] - a[0]), abs(b[1] - a[1]), 1)
    t = np.linspace(0.0, 1.0, steps + 1)
    x, y = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
    out = set()
    for cx in (np.floor(x + 0.5 - 1e-9), np.ceil(x - 0.5 + 1e-9)):
        for cy in (np.floor(y + 0.5 - 1e-9), np.ceil(y - 0.5 + 1e-9)):
            out |= set(zip(cx.astype(int).tolist(), cy.astype(int).tolist(), strict=True))
    return out


def _sea_runs(grid: MissionGrid, ix: int, rows: tuple[int, int]) -> list[set]:
    """The runs of sea cells of column ``ix`` within ``rows``."""
    runs, run = [], set()
    for iy in range(rows[0], rows[1] + 1):
        if grid.ocean[ix, iy]:
            run.add((ix, iy))
        elif run:
            runs, run = [*runs, run], set()
    return [*runs, run] if run else runs


@pytest.mark.parametrize(("start", "rows"), [((0, 0), (0, 24)), ((0, 49), (25, 49))])
@pytest.mark.parametrize("budget_m", [30_000.0, BUDGET_13H_M])
def test_the_route_goes_around_land_and_flies_the_sea_it_can_reach(start, rows, budget_m):
    grid = _with_island_and_pocket()
    route = lawnmower_route(grid, start, rows, budget_m)
    legs = list(zip([start, *route], route, strict=False))
    crossed = set().union(*(_cells_crossed(a, b) for a, b in legs))
    assert all(grid.ocean[c] for c in crossed)  # no leg crosses land
    assert route_length_m(start, route, grid.cell_size_m) <= budget_m
    pocket = {(ix, iy) for ix in range(45, 50) for iy in range(0, 5)}
    assert not crossed & pocket  # the sea cut off by the wall is left out
    lines = []  # the columns the pattern flies: a leg along the column over a whole run
    for ix in range(grid.nx):
        runs = [r - pocket for r in _sea_runs(grid, ix, rows) if r - pocket]
        vertical = [_cells_crossed(a, b) for a, b in legs if a[0] == b[0] == ix]
        if any(run <= leg for run in runs for leg in vertical):
            lines.append(ix)
            assert all(run <= crossed for run in runs)  # every run of a flown column
    assert len(lines) >= 3
    # the spacing is the finest that fits: what is left is less than one more line would cost
    line_m = (rows[1] - rows[0]) * grid.cell_size_m
    assert budget_m - route_length_m(start, route, grid.cell_size_m) < line_m


def test_without_land_the_route_is_the_plain_pattern_of_whole_lines():
    route = lawnmower_route(GRID, (3, 2), (0, 24), 25_000.0)
    assert route == [(0, 0), (0, 24), (24, 24), (24, 0), (49, 0), (49, 24)]
