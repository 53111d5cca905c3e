"""Pre-planned lawnmower routes: the baseline an adaptive mission has to beat.

A lawnmower flies its lines at one depth (``"layer"``: the vehicle's ``depth_m``) or, over a
volume, yo-yos between the grid's shallowest and deepest layer along every leg (``"yoyo"``):
the same route, so both baselines drive the same distance.
"""

from __future__ import annotations

import math

from auvsampler.grid import Cell, MissionGrid

LAWNMOWER_DEPTHS = ("layer", "yoyo")
"""The depth plans of a lawnmower (vehicle key ``lawnmower_depth``)."""


def _pattern(start: Cell, lo: int, hi: int, columns: list[int]) -> list[Cell]:
    """Line ends of north-south lines on ``columns``, the first from the row end nearer start."""
    going_up = abs(start[1] - lo) <= abs(start[1] - hi)
    route: list[Cell] = []
    for ix in columns:
        ends = [(ix, lo), (ix, hi)] if going_up else [(ix, hi), (ix, lo)]
        route.extend(c for c in ends if not route or route[-1] != c)
        going_up = not going_up
    return route[1:] if route and route[0] == start else route


def route_length_m(start: Cell, route: list[Cell], cell_size_m: float) -> float:
    """Length of the straight legs from ``start`` through every waypoint of ``route``."""
    cells = [start, *route]
    return cell_size_m * sum(math.dist(a, b) for a, b in zip(cells, cells[1:], strict=False))


def lawnmower_route(grid: MissionGrid, start: Cell, iy_range: tuple[int, int],
                    budget_m: float) -> list[Cell]:
    """North-south lines over the rows ``iy_range`` (inclusive), from column 0 to the last.

    The line spacing is the narrowest whose whole route, counted from ``start`` (the leg to the
    first line end included), fits the distance budget, so the pattern spreads the budget
    evenly over the area. Returns the line ends as waypoints.
    """
    lo, hi = iy_range
    if not (0 <= lo <= hi < grid.ny):
        raise ValueError(f"rows {iy_range} are outside the grid's 0..{grid.ny - 1}")
    width_cells = grid.nx - 1
    best = _pattern(start, lo, hi, [0, width_cells])
    for n in range(3, grid.nx + 1):
        columns = sorted({round(k * width_cells / (n - 1)) for k in range(n)})
        route = _pattern(start, lo, hi, columns)
        if route_length_m(start, route, grid.cell_size_m) > budget_m:
            break
        best = route
    return best


def lawnmower_yoyo_m(depths_m: tuple[float, ...], depth_plan: str) -> tuple[float, float] | None:
    """The yo-yo of every leg of a lawnmower flying ``depth_plan`` over the layers
    ``depths_m``: (shallowest, deepest) for ``"yoyo"``, None (hold the vehicle's depth) for
    ``"layer"``."""
    if depth_plan not in LAWNMOWER_DEPTHS:
        raise ValueError(f"lawnmower depth plan must be one of {', '.join(LAWNMOWER_DEPTHS)}, "
                         f"got {depth_plan!r}")
    return (float(depths_m[0]), float(depths_m[-1])) if depth_plan == "yoyo" else None
