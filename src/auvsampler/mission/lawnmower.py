"""Pre-planned lawnmower routes: the baseline an adaptive mission has to beat.

A lawnmower flies north-south lines over the sea runs of its columns and goes around land
between them (a vehicle cannot drive over an island or a headland, and an operator plans a
survey over the water; :mod:`auvsampler.planner.sea_routes`). On a grid without land that is
the plain pattern of whole lines.

It flies its lines at one depth (``"layer"``: the vehicle's ``depth_m``) or, over a volume,
yo-yos between the grid's shallowest and deepest layer along every leg (``"yoyo"``): the same
route, so both baselines drive the same distance.
"""

from __future__ import annotations

from auvsampler.grid import Cell, MissionGrid
from auvsampler.planner import SeaLegs, line_pattern, route_length_m

__all__ = ["LAWNMOWER_DEPTHS", "lawnmower_route", "lawnmower_yoyo_m", "route_length_m"]

LAWNMOWER_DEPTHS = ("layer", "yoyo")
"""The depth plans of a lawnmower (vehicle key ``lawnmower_depth``)."""


def lawnmower_route(grid: MissionGrid, start: Cell, iy_range: tuple[int, int],
                    budget_m: float) -> list[Cell]:
    """North-south lines over the sea of the rows ``iy_range`` (inclusive), from column 0 to
    the last, around land.

    The line spacing is the narrowest whose whole route, counted from ``start`` (the leg to the
    first line end included) with its legs around land, fits the distance budget, so the
    pattern spreads the budget evenly over the area. Returns the waypoints: the line ends and
    the corners of the legs around land.
    """
    lo, hi = iy_range
    if not (0 <= lo <= hi < grid.ny):
        raise ValueError(f"rows {iy_range} are outside the grid's 0..{grid.ny - 1}")
    width_cells = grid.nx - 1
    legs = SeaLegs(grid)
    best = line_pattern(legs, start, [0, width_cells], lo, hi)
    for n in range(3, grid.nx + 1):
        columns = sorted({round(k * width_cells / (n - 1)) for k in range(n)})
        route = line_pattern(legs, start, columns, lo, hi)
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
