"""Rebuilding an actor from its log (``auvsampler run --resume``).

The log (see :mod:`auvsampler.runs.actor_log`) is the actor's whole memory. Replaying it gives
the decision core back exactly: its own cells with their original sample ids (re-assimilated,
never measured again), the peers' cells, the visited set, the next sequence number, the
iteration and waypoint counts and the distance travelled; samples taken after the last closed
cell are fed again so the cell being collected at the crash is completed, not lost. Then the
vehicle carries on to the waypoint it was driving to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from auvsampler.agent import (
    NOT_EVALUATED,
    UNFILED_FLAGS,
    CoreStats,
    DecisionCore,
    parse_sample_id,
)
from auvsampler.depth_profile import DepthPlan
from auvsampler.grid import Cell
from auvsampler.model import Observation


class ResumeError(ValueError):
    """A log that cannot be resumed (another vehicle's, or no mission record)."""


@dataclass
class ResumeState:
    """What a log says about an interrupted mission."""

    vehicle: str
    mission_start_posix_s: float
    duration_s: float
    last_time_s: float = 0.0
    own_cells: list[Observation] = field(default_factory=list)
    peer_cells: dict[str, list[Observation]] = field(default_factory=dict)
    samples: list[dict[str, Any]] = field(default_factory=list)
    decisions: list[dict[str, Any]] = field(default_factory=list)
    tracks: list[dict[str, Any]] = field(default_factory=list)
    metrics: list[dict[str, Any]] = field(default_factory=list)
    waypoints_set: list[Cell] = field(default_factory=list)
    route_steps_taken: int = 0
    waypoints_reached: int = 0
    pending_waypoint: Cell | None = None
    pending_depth_plan: DepthPlan | None = None
    last_reached: Cell | None = None
    plan_restarts: int = 0
    resumes: int = 0
    wall_seconds: float = 0.0
    messages_sent: int = 0
    messages_lost: int = 0
    ocean_samples_missing: int = 0
    qc_samples: list[tuple[float, float, int, float, float]] = field(default_factory=list)
    """(time, value or NaN, flag, lat, lon) of every sample quality control flagged, in its
    order."""
    peer_rejects: dict[str, dict[str, int]] = field(default_factory=dict)
    """What the vehicle refused of its peers, per peer and reason, as last logged."""
    ended: bool = False

    @property
    def next_sequence(self) -> int:
        seqs = [parse_sample_id(o.sample_id)[1] for o in self.own_cells]
        return max(seqs) + 1 if seqs else 0

    @property
    def last_cell_time_s(self) -> float:
        return max((o.time_s for o in self.own_cells), default=-math.inf)

    def open_samples(self) -> list[dict[str, Any]]:
        """Samples taken after the last closed own cell: the cell open at the crash."""
        t_cell = self.last_cell_time_s
        return [s for s in self.samples if s["t"] > t_cell + 1e-9]

    @property
    def distance_m(self) -> float:
        return float(self.tracks[-1].get("distance_m", 0.0)) if self.tracks else 0.0

    @property
    def next_metrics_s(self) -> float | None:
        return max(r["time_s"] for r in self.metrics) if self.metrics else None


def _observation(rec: dict[str, Any], source: str) -> Observation:
    """A logged cell (a record without ``layer``, from before layers were logged: layer 0)."""
    return Observation(cell=(int(rec["ix"]), int(rec["iy"])), value_c=float(rec["value_c"]),
                       noise_var_c2=float(rec["noise_var_c2"]), sample_id=str(rec["id"]),
                       time_s=float(rec["t"]), source=source, layer=int(rec.get("layer", 0)),
                       n_samples=int(rec.get("n", 0)))


def resume_state(records: list[dict[str, Any]], vehicle: str) -> ResumeState:
    """Read an actor log into a :class:`ResumeState` (raises ResumeError if it is unusable)."""
    if not records or records[0].get("k") != "mission":
        raise ResumeError("the log does not start with a mission record")
    head = records[0]
    if head.get("vehicle") != vehicle:
        raise ResumeError(f"the log is vehicle {head.get('vehicle')!r}'s, not {vehicle!r}'s")
    state = ResumeState(vehicle, float(head["mission_start_posix_s"]), float(head["duration_s"]))
    seen_ids: set[str] = set()
    for rec in records:
        kind = rec["k"]
        t = rec.get("t")
        if isinstance(t, int | float):
            state.last_time_s = max(state.last_time_s, float(t))
        if kind == "sample":
            flag = rec.get("qc", NOT_EVALUATED)
            if flag not in UNFILED_FLAGS:  # failed or missing: kept, never filed
                state.samples.append(rec)
            if flag != NOT_EVALUATED:
                value = rec.get("value_c")
                state.qc_samples.append((float(rec["t"]),
                                         math.nan if value is None else float(value), flag,
                                         float(rec["lat_deg"]), float(rec["lon_deg"])))
        elif kind == "cell":
            if rec["id"] not in seen_ids:
                seen_ids.add(rec["id"])
                state.own_cells.append(_observation(rec, vehicle))
        elif kind == "peer_cell":
            if rec["id"] not in seen_ids:
                seen_ids.add(rec["id"])
                source = str(rec["source"])
                state.peer_cells.setdefault(source, []).append(_observation(rec, source))
        elif kind == "decision":
            state.decisions.append(rec["record"])
        elif kind == "track":
            state.tracks.append(rec)
        elif kind == "metrics":
            state.metrics.append(rec["row"])
        elif kind == "waypoint":
            cell = (int(rec["cell"][0]), int(rec["cell"][1]))
            if rec["event"] == "set":
                state.waypoints_set.append(cell)
                state.pending_waypoint = cell
                state.pending_depth_plan = DepthPlan.from_record(rec)
                state.route_steps_taken += bool(rec.get("from_route"))
            elif rec["event"] == "reached":
                state.waypoints_reached += 1
                state.last_reached = cell
                if state.pending_waypoint == cell:
                    state.pending_waypoint = state.pending_depth_plan = None
        elif kind == "event" and rec.get("what") == "plan_restart":
            state.plan_restarts += 1
        elif kind == "resume":
            state.resumes += 1
        elif kind == "event" and rec.get("what") == "peer_rejects":
            state.peer_rejects = rec.get("rejects") or {}
        elif kind == "status":
            if "peer_rejects" in rec:  # counts of all runs so far, like the events'
                state.peer_rejects = rec["peer_rejects"] or {}
            state.wall_seconds = float(rec.get("wall_seconds", state.wall_seconds))
            state.messages_sent = int(rec.get("messages_sent", state.messages_sent))
            state.messages_lost = int(rec.get("messages_lost", state.messages_lost))
            state.ocean_samples_missing = int(rec.get("ocean_samples_missing",
                                                      state.ocean_samples_missing))
        elif kind == "end":
            state.ended = True
    return state


def restore_core(core: DecisionCore, state: ResumeState) -> list[dict[str, Any]]:
    """Put a fresh core (built with ``first_sequence=state.next_sequence``) back where the log
    left it. Returns the open-cell samples it fed again (their cells may close now)."""
    reopen = state.open_samples()
    core.restore(
        own=state.own_cells, peer_cells=state.peer_cells,
        stats=CoreStats(
            samples=len(state.samples), own_cells=len(state.own_cells),
            peer_cells_received=sum(len(c) for c in state.peer_cells.values()),
            waypoints_reached=state.waypoints_reached,
            decisions=sum(1 for d in state.decisions if not d.get("planned_first")),
            distance_m=state.distance_m,
            planning_time_s=float(sum(d.get("planning_time_s") or 0.0
                                      for d in state.decisions))),
        last_fix_latlon=((float(state.tracks[-1]["lat_deg"]), float(state.tracks[-1]["lon_deg"]))
                         if state.tracks else None),
        open_samples=(([r["t"] for r in reopen], [r["lat_deg"] for r in reopen],
                       [r["lon_deg"] for r in reopen], [r["value_c"] for r in reopen])
                      if reopen else None),
        open_layers=[int(r.get("layer", 0)) for r in reopen],
        open_depths_m=[float(r["depth_m"]) for r in reopen] if all(
            "depth_m" in r for r in reopen) else None)
    return reopen
