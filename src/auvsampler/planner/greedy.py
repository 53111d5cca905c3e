"""The thesis's myopic planner: drive towards the best-scoring reachable candidate cell."""

from __future__ import annotations

import numpy as np

from auvsampler.grid import MissionGrid
from auvsampler.planner.config import PlannerConfig
from auvsampler.planner.depth import column_max
from auvsampler.planner.objectives import Objective
from auvsampler.planner.paths import AStar, MoveGraph
from auvsampler.planner.selection import (
    DecisionContext,
    budget_spent,
    build_context,
    check_grid_array,
    choose_target,
    decide_opening,
    opening_target,
    stop,
)
from auvsampler.planner.state import STOP_BUDGET, Decision, PlannerState


class GreedyPlanner:
    """Chooses the candidate with the highest objective score and follows a shortest path to it.

    On a volume a column scores its best layer's score.

    ``region`` is the vehicle's part of a fixed partition (None: whole grid or Voronoi).
    """

    def __init__(self, config: PlannerConfig, grid: MissionGrid, objective: Objective,
                 region: np.ndarray | None = None) -> None:
        self.config = config
        self.grid = grid
        self.objective = objective
        self.region = region
        self.graph = MoveGraph.of(grid)
        self.astar = AStar()

    def context(self, state: PlannerState) -> DecisionContext:
        return build_context(state, self.config, self.grid, self.graph, self.astar,
                             self.region)

    def decide(self, state: PlannerState) -> Decision:
        ctx = self.context(state)
        if budget_spent(ctx):
            return stop(ctx, STOP_BUDGET)
        cell = opening_target(ctx)
        if cell is not None:
            decision = decide_opening(ctx, cell)
            if decision is not None:
                return decision
        scores = check_grid_array(
            "score grid", column_max(self.objective.score_grid(state.model, ctx.visited)),
            self.grid)
        return choose_target(ctx, scores)
