"""Survey lines over the sea: each line's runs of sea cells, and the legs between them around
land.

A line is a column (``"ns"``: constant ``ix``) or a row (``"ew"``: constant ``iy``) of the
grid. It is flown over its runs of sea cells; each run's first end is reached by a straight leg
where that leg crosses only sea cells, else by the shortest path over the sea (no diagonal
cutting a land corner), its corners cut where a straight leg stays at sea. The lawnmower's
route (:mod:`auvsampler.mission.lawnmower`) and the sweep's choice of line direction
(:mod:`auvsampler.planner.orientation`) count their distance so.
"""

from __future__ import annotations

import math

import numpy as np

from auvsampler.grid import Cell, MissionGrid
from auvsampler.planner.paths import MoveGraph, Reach


def line_cell(axis: str, line: int, position: int) -> Cell:
    """The cell at ``position`` along ``line``."""
    return (line, position) if axis == "ns" else (position, line)


def along(axis: str, cell: Cell) -> int:
    """A cell's position along lines of ``axis``."""
    return cell[1] if axis == "ns" else cell[0]


def sea_runs(sea: np.ndarray, axis: str, line: int, lo: int, hi: int) -> list[tuple[int, int]]:
    """The maximal runs (first, last position) of sea cells of ``line`` within positions
    ``lo..hi``, in increasing position."""
    runs: list[tuple[int, int]] = []
    first: int | None = None
    for pos in range(lo, hi + 1):
        wet = bool(sea[line_cell(axis, line, pos)])
        if wet and first is None:
            first = pos
        if not wet and first is not None:
            runs.append((first, pos - 1))
            first = None
    if first is not None:
        runs.append((first, hi))
    return runs


def route_length_m(start: Cell, route: list[Cell], cell_size_m: float) -> float:
    """Length of the straight legs from ``start`` through every waypoint of ``route``."""
    cells = [start, *route]
    return cell_size_m * sum(math.dist(a, b) for a, b in zip(cells, cells[1:], strict=False))


class SeaLegs:
    """Legs between cells that stay at sea (module docstring). Searches are kept per starting
    cell."""

    def __init__(self, grid: MissionGrid) -> None:
        self.grid = grid
        self.sea = grid.ocean
        self._land = ~self.sea
        self._reach: dict[Cell, Reach] = {}

    def clear(self, a: Cell, b: Cell) -> bool:
        """Whether the straight leg from the centre of ``a`` to that of ``b`` crosses only sea
        cells (sampled at an eighth of a cell; a point on the border of two cells counts in
        both)."""
        steps = 8 * max(abs(b[0] - a[0]), abs(b[1] - a[1]), 1)
        t = np.linspace(0.0, 1.0, steps + 1)
        x = a[0] + t * (b[0] - a[0])
        y = a[1] + t * (b[1] - a[1])
        for fx in (np.floor(x + 0.5 - 1e-9), np.ceil(x - 0.5 + 1e-9)):
            for fy in (np.floor(y + 0.5 - 1e-9), np.ceil(y - 0.5 + 1e-9)):
                if not self.sea[fx.astype(int), fy.astype(int)].all():
                    return False
        return True

    def leg(self, a: Cell, b: Cell) -> list[Cell] | None:
        """Waypoints from ``a`` (exclusive) to ``b`` (inclusive) over the sea; None if ``b``
        cannot be reached from ``a``."""
        if a == b:
            return []
        if self.clear(a, b):
            return [b]
        reach = self._reach.get(a)
        if reach is None:
            reach = self._reach[a] = MoveGraph.of(self.grid).search(
                a, self._land, np.zeros_like(self._land))
        path = reach.path_to(b)
        if not path:
            return None
        out: list[Cell] = []
        here, i = a, 0
        while i < len(path):  # from each waypoint the farthest path cell a straight leg reaches
            j = len(path) - 1
            while j > i and not self.clear(here, path[j]):
                j -= 1
            here = path[j]
            out.append(here)
            i = j + 1
        return out


def line_pattern(legs: SeaLegs, start: Cell, lines: list[int], lo: int, hi: int,
                 axis: str = "ns", sea: np.ndarray | None = None) -> list[Cell]:
    """Waypoints of ``lines`` flown over their runs of ``sea`` (default: the grid's) within
    positions ``lo..hi``, the legs between them at sea. Each line is flown from the end of its
    sea nearer the vehicle (without land: alternately one way and back, the first from the end
    nearer ``start``); runs the vehicle cannot reach are left out."""
    wet = legs.sea if sea is None else sea
    route: list[Cell] = []
    here = start
    for line in lines:
        runs = sea_runs(wet, axis, line, lo, hi)
        if not runs:
            continue
        forward = abs(along(axis, here) - runs[0][0]) <= abs(along(axis, here) - runs[-1][1])
        ordered = runs if forward else [(b, a) for a, b in reversed(runs)]
        for first, last in ordered:
            ends = [line_cell(axis, line, p) for p in ((first,) if first == last
                                                       else (first, last))]
            to_first = legs.leg(here, ends[0])
            if to_first is None:
                continue
            route.extend(to_first)
            if len(ends) == 2:
                route.append(ends[1])  # along the run: sea throughout
            here = ends[-1]
    return route
