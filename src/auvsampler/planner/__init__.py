"""Planners: choose a vehicle's next waypoint from its field model and what the fleet did.

``build_planner(config, grid, vehicle_index, n_vehicles)`` gives a :class:`Planner` whose
``decide(PlannerState) -> Decision`` never raises for situations a mission runs into (boxed in,
nothing left, budget spent): it stops with a ``stop_reason`` instead. Modules: ``config``
(the ``[planner]`` table), ``objectives`` (score grids and path gains), ``regions`` (partitions,
Voronoi, peer exclusion, safety radius), ``paths`` (move rules, Dijkstra, the thesis's A*),
``selection`` (candidates, relaxations, waypoints), ``greedy`` and ``lookahead``, ``depth``
(depth plans of legs on a grid of several depth layers), ``sea_routes`` (survey lines over the
sea and the legs around land between them, as a lawnmower flies them).

A planner keeps only caches (its move graph and A* node grid), never mission state: the same
state always gives the same decision, so a restarted agent resumes where it was. One planner
serves one vehicle; do not call ``decide`` on it from two threads at once.
"""

from auvsampler.planner.build import build_planner, check_layers_planned
from auvsampler.planner.config import OBJECTIVES, PARTITIONS, PLANNERS, PlannerConfig
from auvsampler.planner.greedy import GreedyPlanner
from auvsampler.planner.lookahead import LookaheadPlanner
from auvsampler.planner.objectives import Objective, make_objective
from auvsampler.planner.sea_routes import SeaLegs, line_pattern, route_length_m
from auvsampler.planner.state import (
    STOP_BUDGET,
    STOP_NO_PATH,
    STOP_NOTHING_LEFT,
    Decision,
    Planner,
    PlannerState,
)

__all__ = [
    "OBJECTIVES",
    "PARTITIONS",
    "PLANNERS",
    "STOP_BUDGET",
    "STOP_NOTHING_LEFT",
    "STOP_NO_PATH",
    "Decision",
    "GreedyPlanner",
    "LookaheadPlanner",
    "Objective",
    "Planner",
    "PlannerConfig",
    "PlannerState",
    "SeaLegs",
    "build_planner",
    "check_layers_planned",
    "line_pattern",
    "make_objective",
    "route_length_m",
]
