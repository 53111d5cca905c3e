"""Non-myopic planning: beam search over sequences of straight legs.

A plan is a chain of straight legs (any of the eight directions, 1..``max_leg_cells`` cells
each) over free cells, grown until it is at least ``horizon_cells`` cell sizes long. Its gain is
the objective's path gain over the candidate cells it crosses (for variance reduction the joint
reduction of all of them, so overlapping cells are not counted twice). With
``distance_normalised`` a plan scores gain / max(length_m, horizon_m): gain per metre, fair
between straight and diagonal legs, with plans that stop short of the horizon (dead ends)
charged for the full horizon. The search keeps the ``beam_width`` best unfinished plans (by
gain per metre so far) at each depth and stops after ``max_evaluations`` plans (which keeps a
decision deterministic) or when ``time_budget_s`` has passed since the decision began (a safety
cap for slow machines), answering with the best plan found so far. Where the objective can
(a GP's joint reductions, :class:`~auvsampler.gp.reductions.PathPrefixes`), a plan's legs are
scored at every length at once, from the plan's own work. When no plan gains anything (the
vehicle is boxed in, or nothing worth sampling lies within the horizon) it falls back to the
greedy choice, which can cross visited cells and reach far targets.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from auvsampler.blas_threads import one_blas_thread
from auvsampler.grid import Cell, MissionGrid
from auvsampler.planner.config import PlannerConfig
from auvsampler.planner.objectives import Objective, PathGain
from auvsampler.planner.paths import AStar, MoveGraph
from auvsampler.planner.selection import (
    DecisionContext,
    budget_spent,
    build_context,
    check_grid_array,
    choose_target,
    decide_opening,
    finish,
    opening_target,
    stop,
)
from auvsampler.planner.state import STOP_BUDGET, STOP_NOTHING_LEFT, Decision, PlannerState

_AXES = ((1, 0), (-1, 0), (0, 1), (0, -1))
_DIRECTIONS = {"axes": _AXES, "all": (*_AXES, (1, 1), (1, -1), (-1, 1), (-1, -1))}


@dataclass(frozen=True)
class Plan:
    """A chain of legs from the vehicle's cell (exclusive)."""

    cells: tuple[Cell, ...]
    length_m: float
    gain: float
    last_direction: tuple[int, int] | None


class LookaheadPlanner:
    """Beam search over straight legs with an evaluation and a time budget (module docstring)."""

    def __init__(self, config: PlannerConfig, grid: MissionGrid, objective: Objective,
                 region: np.ndarray | None = None) -> None:
        self.config = config
        self.grid = grid
        self.objective = objective
        self.region = region
        self.graph = MoveGraph.of(grid)
        self.astar = AStar()
        self.last_evaluations = 0

    def decide(self, state: PlannerState) -> Decision:
        # a decision's products are small (a few rows at a time): BLAS threads only contend
        # there (at 2 500 cells a decision took 4-5 times longer with two threads on a busy
        # machine); the fast simulator runs on one thread throughout
        with one_blas_thread():
            return self._decide(state)

    def _decide(self, state: PlannerState) -> Decision:
        ctx = build_context(state, self.config, self.grid, self.graph, self.astar,
                             self.region)
        if budget_spent(ctx):
            return stop(ctx, STOP_BUDGET)
        cell = opening_target(ctx)
        if cell is not None:
            decision = decide_opening(ctx, cell)
            if decision is not None:
                return decision
        scored = self.objective.evaluate(state.model, ctx.visited)
        scores = check_grid_array("score grid", scored.scores, self.grid)
        tier = next((t for t in ctx.tiers(scores) if t.candidates.any()), None)
        if tier is None:
            return stop(ctx, STOP_NOTHING_LEFT)
        gain = scored.path_gain(tier.candidates)
        plan = self.search(ctx, gain)
        if plan is not None and gain.prefixes is not None:
            # the score reported is the chosen plan's gain scored on its own (the search's
            # shared scoring equals it to round-off)
            plan = replace(plan, gain=gain(plan.cells))
        if plan is None or not plan.gain > 0:
            ctx.notes.append("look-ahead found no gain within its horizon: greedy choice")
            return choose_target(ctx, scores)
        ctx.notes.extend(tier.notes)
        return finish(ctx, plan.cells[-1], list(plan.cells), self.plan_score(plan))

    # -- search ----------------------------------------------------------------------------
    @property
    def horizon_m(self) -> float:
        return self.config.horizon_cells * self.grid.cell_size_m

    def plan_score(self, plan: Plan) -> float:
        if not self.config.distance_normalised:
            return plan.gain
        return plan.gain / max(plan.length_m, self.horizon_m)

    def legs(self, ctx: DecisionContext, plan: Plan) -> Iterator[tuple[tuple[Cell, ...], float,
                                                                       tuple[int, int]]]:
        """Straight legs from the end of ``plan`` over free cells not already in it."""
        grid = self.grid
        start = plan.cells[-1] if plan.cells else ctx.start
        taken = set(plan.cells)
        taken.add(ctx.start)
        budget = ctx.budget_m
        hard, soft = ctx.hard, ctx.soft
        for d in _DIRECTIONS[self.config.leg_directions]:
            if plan.last_direction is not None and (
                d == plan.last_direction or d == (-plan.last_direction[0], -plan.last_direction[1])
            ):
                continue
            step_m = grid.cell_size_m * (math.sqrt(2.0) if d[0] and d[1] else 1.0)
            cells: list[Cell] = []
            x, y = start
            length = plan.length_m
            for _ in range(self.config.max_leg_cells):
                nxt = (x + d[0], y + d[1])
                if not grid.contains(nxt) or hard[nxt] or soft[nxt] or nxt in taken:
                    break
                if d[0] and d[1] and (hard[x + d[0], y] or hard[x, y + d[1]]):
                    break
                if budget is not None and length + step_m > budget + 1e-6:
                    break
                length += step_m
                cells.append(nxt)
                x, y = nxt
                yield tuple(cells), length, d

    def search(self, ctx: DecisionContext, gain: PathGain) -> Plan | None:
        """Best plan found within the time budget (None if none was evaluated)."""
        cfg = self.config
        deadline = ctx.t0 + cfg.time_budget_s
        horizon = self.horizon_m - 1e-6
        frontier = [Plan((), 0.0, 0.0, None)]
        best: Plan | None = None
        seen: set[tuple[Cell, ...]] = set()
        self.last_evaluations = 0
        while frontier:
            unfinished: list[tuple[float, int, Plan]] = []
            for plan in frontier:
                legs = list(self.legs(ctx, plan))
                longest = {direction: leg for leg, _, direction in legs}
                along: dict[tuple[int, int], list[float]] = {}  # gains of each leg's prefixes
                for leg, length_m, direction in legs:
                    cells = plan.cells + leg
                    if cells in seen:
                        continue
                    if (self.last_evaluations >= cfg.max_evaluations
                            or time.perf_counter() >= deadline):
                        return best
                    seen.add(cells)
                    if gain.prefixes is None:
                        value = gain(cells)
                    else:  # every length of every leg at once, from the plan's work
                        if not along:
                            along = dict(zip(longest, gain.prefix_gains(
                                plan.cells, list(longest.values())), strict=True))
                        value = along[direction][len(leg) - 1]
                    new = Plan(cells, length_m, value, direction)
                    self.last_evaluations += 1
                    if best is None or self._better(new, best):
                        best = new
                    if length_m < horizon:
                        rate = new.gain / length_m
                        unfinished.append((rate, len(seen), new))
            frontier = [p for _, _, p in heapq.nlargest(cfg.beam_width, unfinished,
                                                         key=lambda t: (t[0], -t[1]))]
        return best

    def _better(self, a: Plan, b: Plan) -> bool:
        sa, sb = self.plan_score(a), self.plan_score(b)
        if sa != sb:
            return sa > sb
        return a.length_m < b.length_m
