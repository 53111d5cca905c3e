"""Adaptive transects: a coarse pilot survey, then the lines the model says are worth most.

The vehicle drives straight lines across its region (north-south columns of cells, or east-west
rows with ``transect_axis = "ew"``), split where land interrupts them. Long straight lines
sample one cell every cell size travelled and pass through cell centres, which is what makes a
lawnmower hard to beat at equal distance; here the *choice* of the next line is the model's:

1. **Pilot.** While lines of the pilot set are left, only they are candidates. The pilot set is
   every ``k``-th line with ``k`` = ``pilot_spacing_factor`` times the spacing a lawnmower would
   use for the distance budget the vehicle has at its first decision (``pilot_spacing_factor =
   0`` skips the pilot). It covers the region coarsely in about ``1 / k`` of the budget, so
   the model learns the field's scales (and the map improves everywhere) early.
2. **Adaptation.** Then every line is a candidate. Each is scored by the objective's path gain
   of its cells (for variance reduction, the joint variance they would remove under the
   current model) per metre of transit plus line, and the best is driven. Lines
   through water the model already predicts well score little and are skipped; lines over
   fronts the learned model marks as uncertain score most.

A line is entered at its end nearest the vehicle; the transit follows the move graph (crossing
visited cells), and the last line is cut short to fit the remaining budget. The planner keeps
no state between decisions but the pilot set, so a restarted vehicle carries on from where it
stands.
"""

from __future__ import annotations

import math

import numpy as np

from auvsampler.grid import Cell, MissionGrid
from auvsampler.planner.config import PlannerConfig
from auvsampler.planner.objectives import Objective, PathGain
from auvsampler.planner.paths import AStar, MoveGraph, Reach, path_length_m
from auvsampler.planner.selection import (
    DecisionContext,
    budget_spent,
    build_context,
    check_grid_array,
    choose_target,
    finish,
    first_leg_length,
    stop,
)
from auvsampler.planner.state import STOP_BUDGET, STOP_NOTHING_LEFT, Decision, PlannerState

NOTE_PILOT = "pilot survey line"

#: A line counts as surveyed when this fraction of its cells has been visited.
SURVEYED_FRACTION = 0.5


def line_segments(grid: MissionGrid, region: np.ndarray, axis: str) -> list[list[Cell]]:
    """Maximal runs of sea cells of the region along each column (``"ns"``) or row (``"ew"``)."""
    sea = region & grid.ocean
    segments: list[list[Cell]] = []
    outer = range(grid.nx) if axis == "ns" else range(grid.ny)
    for k in outer:
        run: list[Cell] = []
        inner = range(grid.ny) if axis == "ns" else range(grid.nx)
        for j in inner:
            cell = (k, j) if axis == "ns" else (j, k)
            if sea[cell]:
                run.append(cell)
            elif run:
                segments.append(run)
                run = []
        if run:
            segments.append(run)
    return segments


class TransectPlanner:
    """Pilot lines, then the best line per metre under the current model (module docstring).

    It decides at each line end with the model that holds the line just driven (a plan made
    before driving a line would not know what the line removed), so ``plans_ahead`` is False.
    """

    plans_ahead = False

    def __init__(self, config: PlannerConfig, grid: MissionGrid, objective: Objective,
                 region: np.ndarray | None = None) -> None:
        self.config = config
        self.grid = grid
        self.objective = objective
        self.region = np.ones(grid.shape, bool) if region is None else region
        self.graph = MoveGraph.of(grid)
        self.astar = AStar()
        self.axis = config.transect_axis
        self.segments = line_segments(grid, self.region, self.axis)
        self._pilot: set[int] | None = None
        self._committed: list[Cell] | None = None

    # -- pilot ------------------------------------------------------------------------------
    def _line_index(self, segment: list[Cell]) -> int:
        return segment[0][0] if self.axis == "ns" else segment[0][1]

    def pilot_lines(self, budget_m: float | None) -> set[int]:
        """Line indices of the pilot survey (computed once, from the first decision's budget)."""
        if self._pilot is None:
            self._pilot = self._make_pilot(budget_m)
        return self._pilot

    def _make_pilot(self, budget_m: float | None) -> set[int]:
        factor = self.config.pilot_spacing_factor
        lines = sorted({self._line_index(s) for s in self.segments})
        if factor <= 0 or budget_m is None or len(lines) < 3:
            return set()
        cell_m = self.grid.cell_size_m
        sea_m = sum(len(s) for s in self.segments) * cell_m
        width = lines[-1] - lines[0]
        # a lawnmower over these lines with spacing s cells covers sea_m / s of line plus
        # about the region's width in transit: the spacing that spends the budget
        spacing = max(1.0, sea_m / max(budget_m - width * cell_m, cell_m))
        first, last = lines[0], lines[-1]
        n = max(2, int(round((last - first + 1) / (factor * spacing))))
        strip = (last - first + 1) / n  # one pilot line in the middle of each of n strips
        return {int(math.floor(first + (k + 0.5) * strip)) for k in range(n)}

    # -- decisions --------------------------------------------------------------------------
    def decide(self, state: PlannerState) -> Decision:
        ctx = build_context(state, self.config, self.grid, self.graph, self.astar, self.region)
        if budget_spent(ctx):
            return stop(ctx, STOP_BUDGET)
        scored = self.objective.evaluate(state.model, ctx.visited)
        scores = check_grid_array("score grid", scored.scores, self.grid)
        tier = next((t for t in ctx.tiers(scores) if t.candidates.any()), None)
        if tier is None:
            return stop(ctx, STOP_NOTHING_LEFT)
        gain = scored.path_gain(tier.candidates)
        committed = self._take_committed(ctx)
        if committed:
            return finish(ctx, committed[-1], committed, None)
        pilot = self.pilot_lines(ctx.budget_m)
        open_pilot = [s for s in self.segments
                      if self._line_index(s) in pilot and not self._surveyed(ctx, s)]
        candidates = open_pilot or [s for s in self.segments if not self._surveyed(ctx, s)]
        best = self._best_line(ctx, candidates, gain, nearest_first=bool(open_pilot))
        if best is None:
            ctx.notes.append("no line left worth driving: greedy choice")
            return choose_target(ctx, scores)
        path, score = best
        self._committed = path if len(path) > first_leg_length(path, ctx.start) else None
        if open_pilot:
            ctx.notes.append(NOTE_PILOT)
        ctx.notes.extend(tier.notes)
        return finish(ctx, path[-1], path, score)

    def _take_committed(self, ctx: DecisionContext) -> list[Cell]:
        """The rest of the line chosen at the last decision, when the vehicle is at its entry.

        Choosing a line and then reconsidering at its entry would let the transit's own
        samples talk the vehicle out of the line it went there for.
        """
        committed, self._committed = self._committed, None
        if not committed or ctx.start not in committed:
            return []
        rest = committed[committed.index(ctx.start) + 1:]
        if not rest or any(ctx.hard[c] for c in rest):
            return []
        return rest

    def _surveyed(self, ctx: DecisionContext, segment: list[Cell]) -> bool:
        seen = sum(1 for c in segment if ctx.visited[c])
        return seen >= SURVEYED_FRACTION * len(segment)

    def _best_line(self, ctx: DecisionContext, candidates: list[list[Cell]], gain: PathGain,
                   nearest_first: bool = False) -> tuple[list[Cell], float] | None:
        """The line with the best gain per metre (or, for the pilot, the nearest one)."""
        reach = ctx.reach(True)
        cell_m = self.grid.cell_size_m
        budget = ctx.budget_m
        best: tuple[tuple[float, float], float, list[Cell]] | None = None
        for segment in candidates:
            path = self._route(ctx, reach, segment)
            if not path:
                continue
            length = path_length_m(ctx.start, path, cell_m)
            if budget is not None and length > budget + 1e-6:
                while path and path_length_m(ctx.start, path, cell_m) > budget + 1e-6:
                    path = path[:-1]
                if not path:
                    continue
                length = path_length_m(ctx.start, path, cell_m)
            transit = len(path) - len(segment) if len(path) >= len(segment) else 0
            value = gain(path[transit:])
            if not value > 0:
                continue
            rate = value / max(length, cell_m)
            key = (-(length - len(segment) * cell_m), rate) if nearest_first else (rate, -length)
            if best is None or key > best[0]:
                best = (key, rate, path)
        if best is None:
            return None
        return best[2], best[1]

    def _route(self, ctx: DecisionContext, reach: Reach, segment: list[Cell]) -> list[Cell]:
        """Transit to the segment's nearer end, then along it to the other end."""
        ends = (segment, segment[::-1])
        order = min(ends, key=lambda s: (reach.dist_m[s[0]], s[0]))
        entry = order[0]
        if not np.isfinite(reach.dist_m[entry]):
            return []
        if entry == ctx.start:
            return [c for c in order[1:]]
        transit = reach.path_to(entry)
        if not transit:
            return []
        return transit + [c for c in order[1:]]
