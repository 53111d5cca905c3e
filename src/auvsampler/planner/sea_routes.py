"""Survey lines over the sea, and the legs between them around land.

A line is a column (``"ns"``: constant ``ix``) or a row (``"ew"``: constant ``iy``) of the
grid. It is flown over its runs of sea cells (:func:`auvsampler.planner.transects.line_segments`);
each run's first end is reached by a straight leg where that leg crosses only sea cells, else
by the shortest path over the sea (no diagonal cutting a land corner), its corners cut where a
straight leg stays at sea. The lawnmower's route (:mod:`auvsampler.mission.lawnmower`) is laid
and its distance counted so.
"""

from __future__ import annotations

import math

import numpy as np

from auvsampler.grid import Cell, MissionGrid
from auvsampler.planner.paths import MoveGraph, Reach
from auvsampler.planner.transects import line_segments


def along(axis: str, cell: Cell) -> int:
    """A cell's position along lines of ``axis``."""
    return cell[1] if axis == "ns" else cell[0]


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
        self._runs: dict[tuple[int, int, str], dict[int, list[list[Cell]]]] = {}

    def runs(self, lo: int, hi: int, axis: str) -> dict[int, list[list[Cell]]]:
        """Each line's runs of sea cells within positions ``lo..hi``, in increasing position
        (kept per band)."""
        key = (lo, hi, axis)
        if key not in self._runs:
            band = np.zeros(self.grid.shape, bool)
            if axis == "ns":
                band[:, lo:hi + 1] = True
            else:
                band[lo:hi + 1, :] = True
            runs_of: dict[int, list[list[Cell]]] = {}
            for run in line_segments(self.grid, band, axis):
                runs_of.setdefault(run[0][0] if axis == "ns" else run[0][1], []).append(run)
            self._runs[key] = runs_of
        return self._runs[key]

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
                 axis: str = "ns") -> list[Cell]:
    """Waypoints of ``lines`` flown over their runs of sea within positions ``lo..hi``, the
    legs between them at sea. Each line is flown from the end of its sea nearer the vehicle
    (without land: alternately one way and back, the first from the end nearer ``start``);
    runs the vehicle cannot reach are left out."""
    runs_of = legs.runs(lo, hi, axis)
    route: list[Cell] = []
    here = start
    for line in lines:
        runs = runs_of.get(line)
        if not runs:
            continue
        position = along(axis, here)
        forward = (abs(position - along(axis, runs[0][0]))
                   <= abs(position - along(axis, runs[-1][-1])))
        ordered = runs if forward else [run[::-1] for run in reversed(runs)]
        for run in ordered:
            ends = [run[0]] if len(run) == 1 else [run[0], run[-1]]
            to_first = legs.leg(here, ends[0])
            if to_first is None:
                continue
            route.extend(to_first)
            if len(ends) == 2:
                route.append(ends[1])  # along the run: sea throughout
            here = ends[-1]
    return route
