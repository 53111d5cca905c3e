"""What a planner is given (:class:`PlannerState`) and what it answers (:class:`Decision`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from auvsampler.depth_profile import DepthPlan
from auvsampler.grid import Cell
from auvsampler.model import MapModel

STOP_NOTHING_LEFT = "nothing left worth sampling"
STOP_NO_PATH = "no path to any cell worth sampling"
STOP_BUDGET = "distance budget spent"


@dataclass
class PlannerState:
    """Everything one decision depends on.

    ``cell`` is where the vehicle is (or will be when its current waypoint is reached);
    ``visited`` marks the cells sampled by this vehicle and by the peers it heard from;
    ``iteration`` counts the decisions this vehicle has made before this one (0 for the first);
    ``peer_destinations`` are the cells the peers' objectives chose (their targets);
    ``peer_positions_m`` their last known (east_m, north_m) in the grid's local frame;
    ``distance_left_m`` the distance the vehicle may still travel (None: unlimited);
    ``depth_m`` the vehicle's depth where the next leg starts (None: its own hold depth).
    """

    cell: Cell
    model: MapModel
    visited: np.ndarray
    iteration: int
    peer_destinations: dict[str, Cell] = field(default_factory=dict)
    peer_positions_m: dict[str, tuple[float, float]] = field(default_factory=dict)
    distance_left_m: float | None = None
    depth_m: float | None = None


@dataclass
class Decision:
    """The answer of a planner.

    ``path`` runs from the vehicle's cell (exclusive) to ``target`` (inclusive) and
    ``waypoint`` is a cell of it (the first one unless ``step_cells`` says otherwise).
    When the planner stops, ``waypoint`` and ``target`` are None, ``path`` is empty and
    ``stop_reason`` says why. ``notes`` lists the constraints that had to be relaxed or inputs
    that were ignored to reach this decision. On a grid of several depth layers the depth
    plan of the leg to ``waypoint`` (:mod:`auvsampler.planner.depth`); None: the vehicle holds
    its own depth.
    """

    waypoint: Cell | None
    target: Cell | None
    path: list[Cell]
    stop_reason: str | None
    score: float | None = None
    planning_time_s: float = 0.0
    notes: tuple[str, ...] = ()
    depth_plan: DepthPlan | None = None


class Planner(Protocol):
    """Chooses the next waypoint of one vehicle."""

    def decide(self, state: PlannerState) -> Decision: ...
