"""What a decision core answers and keeps: waypoints, what it heard of peers, its counters."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from auvsampler.depth_profile import DepthPlan
from auvsampler.grid import Cell
from auvsampler.planner import Decision


@dataclass(frozen=True)
class Waypoint:
    """Where to drive next: a cell centre, how to fly the leg there in depth (hold a depth or
    yo-yo, and the depth the leg ends at) and the speed to hold."""

    cell: Cell
    lat_deg: float
    lon_deg: float
    depth_plan: DepthPlan
    speed_m_s: float


@dataclass
class PeerState:
    """What this vehicle last heard from one peer."""

    destination: Cell | None = None
    position_m: tuple[float, float] | None = None
    heard_time_s: float = -math.inf
    cells_received: int = 0


@dataclass
class CoreStats:
    """Counters reported in a run's summary."""

    samples: int = 0
    own_cells: int = 0
    peer_cells_received: int = 0
    waypoints_reached: int = 0
    decisions: int = 0
    distance_m: float = 0.0
    planning_time_s: float = 0.0


def decision_record(time_s: float, vehicle: str, iteration: int, cell: Cell,
                    decision: Decision | None, first_waypoint: Cell, **extra: Any
                    ) -> dict[str, Any]:
    """One decisions.jsonl record (``decision`` None: the configured first waypoint)."""
    record: dict[str, Any] = {"time_s": round(float(time_s), 3), "vehicle": vehicle,
                              "iteration": iteration, "cell": list(cell)}
    if decision is None:
        record.update(waypoint=list(first_waypoint), target=None, stop_reason=None)
    else:
        record.update(
            waypoint=None if decision.waypoint is None else list(decision.waypoint),
            target=None if decision.target is None else list(decision.target),
            stop_reason=decision.stop_reason, score=decision.score, notes=list(decision.notes))
        plan = decision.depth_plan
        if plan is not None:
            record["depth_m"] = plan.depth_m
            if plan.yoyo_m is not None:
                record["yoyo_m"] = list(plan.yoyo_m)
            if plan.dwell_m > 0.0:
                record["dwell_m"] = plan.dwell_m
    record.update(extra)
    return record
