"""Adaptive sweep: a lawnmower whose line spacing follows the model's uncertainty.

The vehicle sweeps its region with straight lines (north-south columns, or east-west rows with
``transect_axis = "ew"``) from the side it starts on to the other, like a lawnmower, but where
the next line goes is decided at each line end from the current model:

* the remaining budget fixes how many lines are left (each line costs its length, and the
  transit to the far side of the region is paid once);
* those lines are spread over the columns still ahead with a density proportional to
  ``sd ** spacing_exponent``, ``sd`` being the model's posterior standard deviation averaged
  over each column (``spacing_exponent = 0``: even spacing, a lawnmower that re-plans its
  spacing to the budget it really has left); the next line is the first of them.

Where the learned model expects the prior to be furthest off (fronts, moving water) lines come
closer together; where peers' data or earlier lines already explain the water, they spread out.
For a map error that grows like the square of the gap between lines the spacing that minimises
it goes as ``sd ** -1/2``, hence the default exponent 0.5. Lines interrupted by land are driven
segment by segment; the last line is cut short to fit the budget.
"""

from __future__ import annotations

import math

import numpy as np

from auvsampler.grid import Cell, MissionGrid
from auvsampler.planner.config import PlannerConfig
from auvsampler.planner.objectives import Objective
from auvsampler.planner.paths import AStar, MoveGraph, path_length_m
from auvsampler.planner.selection import (
    DecisionContext,
    budget_spent,
    build_context,
    choose_target,
    finish,
    stop,
)
from auvsampler.planner.state import STOP_BUDGET, Decision, PlannerState
from auvsampler.planner.transects import SURVEYED_FRACTION, line_segments


class SweepPlanner:
    """Lawnmower lines placed by the model's uncertainty, re-planned at every line end."""

    plans_ahead = False

    def __init__(self, config: PlannerConfig, grid: MissionGrid, objective: Objective,
                 region: np.ndarray | None = None) -> None:
        self.config = config
        self.grid = grid
        self.objective = objective
        self.region = np.ones(grid.shape, bool) if region is None else region
        self.graph = MoveGraph(grid)
        self.astar = AStar()
        self.axis = config.transect_axis
        self.segments = line_segments(grid, self.region, self.axis)
        self.lines = sorted({self._line(s) for s in self.segments})
        self._direction: int | None = None

    def _line(self, segment: list[Cell]) -> int:
        return segment[0][0] if self.axis == "ns" else segment[0][1]

    def _position(self, cell: Cell) -> int:
        return cell[0] if self.axis == "ns" else cell[1]

    # -- decisions --------------------------------------------------------------------------
    def decide(self, state: PlannerState) -> Decision:
        ctx = build_context(state, self.config, self.grid, self.graph, self.astar, self.region)
        if budget_spent(ctx) or not self.lines:
            return stop(ctx, STOP_BUDGET)
        here = self._position(ctx.start)
        if self._direction is None:
            middle = (self.lines[0] + self.lines[-1]) / 2.0
            self._direction = 1 if here <= middle else -1
        open_here = [s for s in self._open_segments(ctx) if self._line(s) == here]
        target_line = here if open_here else self.next_line(ctx, state)
        if target_line is None:  # nothing left ahead (land, or the far side reached): turn
            self._direction = -self._direction
            target_line = self.next_line(ctx, state)
        if target_line is None:
            ctx.notes.append("sweep finished: greedy choice")
            scored = self.objective.evaluate(state.model, ctx.visited)
            return choose_target(ctx, np.asarray(scored.scores, float))
        path = self._route(ctx, target_line)
        if not path:
            ctx.notes.append(f"no route to line {target_line}: greedy choice")
            scored = self.objective.evaluate(state.model, ctx.visited)
            return choose_target(ctx, np.asarray(scored.scores, float))
        return finish(ctx, path[-1], path, None)

    def _open_segments(self, ctx: DecisionContext) -> list[list[Cell]]:
        """Segments not yet surveyed that the vehicle can reach (land may cut some off)."""
        reach = ctx.reach(True)
        return [s for s in self.segments if not self._surveyed(ctx, s)
                and (np.isfinite(reach.dist_m[s[0]]) or np.isfinite(reach.dist_m[s[-1]]))]

    def _surveyed(self, ctx: DecisionContext, segment: list[Cell]) -> bool:
        seen = sum(1 for c in segment if ctx.visited[c])
        return seen >= SURVEYED_FRACTION * len(segment)

    def line_weights(self, model: object, ahead: list[int]) -> np.ndarray:
        """``sd ** spacing_exponent`` of each line ahead (its sea cells' mean posterior sd)."""
        sd = np.asarray(model.sd_grid(), float)  # type: ignore[attr-defined]
        sea = self.region & self.grid.ocean & np.isfinite(sd)
        weights = []
        for line in ahead:
            cells = sea[line, :] if self.axis == "ns" else sea[:, line]
            vals = sd[line, :][cells] if self.axis == "ns" else sd[:, line][cells]
            weights.append(float(vals.mean()) if vals.size else 0.0)
        w = np.maximum(np.array(weights), 0.0) ** self.config.spacing_exponent
        if self.config.spacing_exponent == 0:
            w = np.where(np.array(weights) > 0, 1.0, 0.0)
        return w

    def next_line(self, ctx: DecisionContext, state: PlannerState) -> int | None:
        """The first of the lines the remaining budget affords, placed by :meth:`line_weights`."""
        assert self._direction is not None
        here = self._position(ctx.start)
        segments = self._open_segments(ctx)
        open_lines = {self._line(s) for s in segments}
        ahead = [ln for ln in self.lines if (ln - here) * self._direction > 0 and ln in open_lines]
        if not ahead:
            return None
        cell_m = self.grid.cell_size_m
        far = ahead[-1] if self._direction > 0 else ahead[0]
        transit_m = abs(far - here) * cell_m
        lengths = {ln: sum(len(s) for s in segments if self._line(s) == ln) * cell_m
                   for ln in ahead}
        mean_line_m = float(np.mean(list(lengths.values())))
        budget = ctx.budget_m if ctx.budget_m is not None else math.inf
        n_lines = max(1, int((budget - transit_m) // max(mean_line_m, cell_m)))
        if n_lines >= len(ahead):
            return ahead[0] if self._direction > 0 else ahead[-1]
        order = ahead if self._direction > 0 else ahead[::-1]
        w = self.line_weights(state.model, order)
        if not w.sum() > 0:
            return order[0]
        # the line just driven is the centre of a share of the weight and n_lines more shares
        # lie ahead: the next line is one share on, the last half a share from the far side
        cum = np.cumsum(w) / w.sum()
        k = int(np.searchsorted(cum, 1.0 / (n_lines + 0.5)))
        return order[min(k, len(order) - 1)]

    def _route(self, ctx: DecisionContext, line: int) -> list[Cell]:
        """Transit to the nearer end of the line's nearest open segment, then along it."""
        reach = ctx.reach(True)
        best: list[Cell] = []
        best_key: tuple[float, int] | None = None
        for seg in self._open_segments(ctx):
            if self._line(seg) != line:
                continue
            for order in (seg, seg[::-1]):
                entry = order[0]
                d = float(reach.dist_m[entry])
                key = (d, -len(seg))
                if not math.isfinite(d) or (best_key is not None and key >= best_key):
                    continue
                if entry == ctx.start:
                    path = list(order[1:])
                else:
                    transit = reach.path_to(entry)
                    if not transit:
                        continue
                    path = transit + list(order[1:])
                best_key, best = key, path
        cell_m = self.grid.cell_size_m
        budget = ctx.budget_m
        if budget is not None:
            while best and path_length_m(ctx.start, best, cell_m) > budget + 1e-6:
                best = best[:-1]
        return best
