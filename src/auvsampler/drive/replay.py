"""A vehicle's logged mission fed to a fresh decision core: its decisions made again.

Every input of a vehicle's core passes through its
:class:`~auvsampler.mission.vehicle_runner.VehicleRunner`, which logs it as it hands it on
(samples with the sensor noise they had, track fixes, peers' cells and states, arrivals,
plan-ahead calls). :func:`replay_decisions` reads an actor's log (``agent-<vehicle>.log``) and
gives those inputs, in the logged order, to a core built as the fast simulator builds it, and
returns the decisions it makes: the same as the logged ones when the mission decides alike
whichever transport moves it.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.agent import UNFILED_FLAGS
from auvsampler.mission import MissionConfig, build_core, open_mission
from auvsampler.model import Observation
from auvsampler.runs import read_log

DECISION_KEYS = ("iteration", "cell", "waypoint", "target", "stop_reason", "depth_m", "yoyo_m",
                 "dwell_m")
"""What a decision is compared by (the depth plan: on a grid of several layers)."""


class ReplayError(ValueError):
    """A log that cannot be replayed (another vehicle's, resumed, or without a mission)."""


def _decisions(records: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: r.get(k) for k in DECISION_KEYS} for r in records]


def _sample_depths_m(samples: list[dict[str, Any]]) -> np.ndarray | None:
    """The depths logged with samples (None: a log written before samples carried theirs)."""
    if not all("depth_m" in r for r in samples):
        return None
    return np.array([float(r["depth_m"]) for r in samples])


def logged_decisions(log_path: str | Path) -> list[dict[str, Any]]:
    """The decisions a log holds, by :data:`DECISION_KEYS`."""
    return _decisions(r["record"] for r in read_log(log_path) if r["k"] == "decision")


def replay_decisions(mission: MissionConfig, log_path: str | Path, vehicle: str
                     ) -> list[dict[str, Any]]:
    """The decisions a fresh core makes from the inputs logged in ``log_path``."""
    return replay(mission, log_path, vehicle)[1]


def replay(mission: MissionConfig, log_path: str | Path, vehicle: str
           ) -> tuple[Any, list[dict[str, Any]]]:
    """A fresh core given the inputs logged in ``log_path``, and the decisions it made (its
    map is then the one those inputs make)."""
    records = read_log(log_path)
    if not records or records[0].get("k") != "mission":
        raise ReplayError(f"{log_path} does not start with a mission record")
    if records[0].get("vehicle") != vehicle:
        raise ReplayError(f"{log_path} is vehicle {records[0].get('vehicle')!r}'s log")
    if any(r["k"] == "resume" for r in records):
        raise ReplayError(f"{log_path} holds a resumed mission; replay reads one run")
    setup = open_mission(mission, float(records[0]["duration_s"]))
    made: list[dict[str, Any]] = []
    core = build_core(setup, setup.vehicle(vehicle), on_decision=made.append)
    samples: list[dict[str, Any]] = []
    started = False

    def feed_samples() -> None:
        if samples:
            times_s, lat_deg, lon_deg, values_c = (
                np.array([r[k] for r in samples], float)
                for k in ("t", "lat_deg", "lon_deg", "value_c"))
            core.add_samples(times_s, lat_deg, lon_deg, values_c,
                             layers=np.array([int(r.get("layer", 0)) for r in samples]),
                             depths_m=_sample_depths_m(samples))
            samples.clear()

    for r in records[1:]:
        kind = r["k"]
        if kind == "sample":
            if r.get("qc") not in UNFILED_FLAGS:  # failed or missing: never filed
                samples.append(r)
            continue
        feed_samples()
        if kind == "track":
            core.add_position(r["t"], r["lat_deg"], r["lon_deg"],
                              travelled=not r.get("jumped", False))
        elif kind == "peer_cell":
            core.merge_peer_observations([Observation(
                (int(r["ix"]), int(r["iy"])), float(r["value_c"]), float(r["noise_var_c2"]),
                str(r["id"]), float(r["t"]), str(r["source"]), int(r.get("layer", 0)),
                int(r.get("n", 0)))],
                peer=str(r["source"]))
        elif kind == "peer_state":
            dest, pos = r.get("destination"), r.get("position_m")
            core.set_peer_state(str(r["peer"]), float(r["t"]),
                                destination=None if dest is None else (int(dest[0]),
                                                                       int(dest[1])),
                                position_m=None if pos is None else (float(pos[0]),
                                                                     float(pos[1])))
        elif kind == "decision" and not started:
            started = True
            core.start(float(r["record"]["time_s"]))
        elif kind == "plan_ahead":
            core.plan_ahead(float(r["t"]))
        elif kind == "waypoint" and r["event"] == "reached":
            core.waypoint_reached(float(r["t"]))
    feed_samples()
    return core, _decisions(made)
