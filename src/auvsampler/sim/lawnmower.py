"""Pre-planned lawnmower routes: the baseline an adaptive mission has to beat."""

from __future__ import annotations

from auvsampler.grid import Cell, MissionGrid


def lawnmower_route(grid: MissionGrid, start: Cell, iy_range: tuple[int, int],
                    budget_m: float) -> list[Cell]:
    """North-south lines over the rows ``iy_range`` (inclusive), stepping west from ``start``.

    The line spacing is the narrowest whose whole pattern fits the distance budget, so the
    pattern spreads the budget evenly over the area. Returns the line ends as waypoints.
    """
    lo, hi = iy_range
    if not (0 <= lo <= hi < grid.ny):
        raise ValueError(f"rows {iy_range} are outside the grid's 0..{grid.ny - 1}")
    cell_m = grid.cell_size_m
    line_m = (hi - lo) * cell_m
    width_cells = grid.nx - 1
    n_lines = 2
    for n in range(2, grid.nx + 1):
        spacing = width_cells / (n - 1)
        total = n * line_m + (n - 1) * spacing * cell_m + abs(start[1] - lo) * cell_m
        if total > budget_m:
            break
        n_lines = n
    columns = sorted({round(k * width_cells / (n_lines - 1)) for k in range(n_lines)})
    near_start_first = abs(start[1] - lo) <= abs(start[1] - hi)
    route: list[Cell] = []
    going_up = near_start_first
    for ix in columns:
        ends = [(ix, lo), (ix, hi)] if going_up else [(ix, hi), (ix, lo)]
        route.extend(c for c in ends if not route or route[-1] != c)
        going_up = not going_up
    if route and route[0] == start:
        route = route[1:]
    return route
