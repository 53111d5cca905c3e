"""The fast simulator: the decision core of every vehicle driven by a simulated clock.

Vehicles are kinematic: they drive straight legs between waypoint cell centres at their set
speed. A sample is taken every ``sensor.sample_interval_s`` simulated seconds at the vehicle's
position, from the ocean field through the same reader the ocean server uses. Events (a
vehicle reaching its waypoint) are processed in time order; messages between vehicles go
through the link model and are delivered in time order before each event.

With a perfect link every vehicle knows the same data at the same time, so the vehicles share
one GP (exactly equivalent to one GP each, and that GP is also the combined map); otherwise each
vehicle carries its own and a separate combined GP holds every vehicle's cells.
"""

from __future__ import annotations

import heapq
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from auvsampler.agent.aggregation import ClosedCell
from auvsampler.agent.core import DecisionCore
from auvsampler.gp.online import learned_summary
from auvsampler.mission.assembly import (
    STOP_MISSION_END,
    MissionSetup,
    build_core,
    open_mission,
    stream_rng,
)
from auvsampler.mission.config import MissionConfig, mission_to_toml
from auvsampler.mission.links import LinkModel
from auvsampler.mission.metrics import mae_c, rmse_c
from auvsampler.mission.ocean_time import OceanTime
from auvsampler.mission.summary import (
    metrics_row,
    metrics_summary,
    model_metrics,
    own_cells,
    vehicle_summary,
)
from auvsampler.model import Observation
from auvsampler.runs.layout import COMBINED_MODEL, SUMMARY_FILE
from auvsampler.runs.writer import RunWriter


@dataclass
class _Vehicle:
    """Kinematic state of one simulated vehicle."""

    name: str
    core: DecisionCore
    depth_m: float
    speed_m_s: float
    pos_m: np.ndarray
    leg_from_m: np.ndarray
    leg_to_m: np.ndarray
    leg_start_s: float
    leg_end_s: float
    next_sample_s: float = 0.0
    next_track_s: float = 0.0
    done: bool = False
    stop_reason: str | None = None

    def position_at(self, t_s: float) -> np.ndarray:
        return self.positions_at(np.array([t_s]))[0]

    def positions_at(self, times_s: np.ndarray) -> np.ndarray:
        """(n, 2) east/north of the vehicle at times on its current leg."""
        if self.done or self.leg_end_s <= self.leg_start_s:
            end = self.leg_to_m if self.done else self.leg_from_m
            return np.tile(end, (len(times_s), 1))
        f = np.clip((times_s - self.leg_start_s) / (self.leg_end_s - self.leg_start_s), 0, 1)
        return self.leg_from_m + f[:, None] * (self.leg_to_m - self.leg_from_m)


@dataclass
class _Message:
    deliver_s: float
    seq: int
    sender: str
    receiver: str
    cells: list[Observation]
    destination: tuple[int, int] | None
    position_m: tuple[float, float]
    sent_s: float

    def __lt__(self, other: _Message) -> bool:
        return (self.deliver_s, self.seq) < (other.deliver_s, other.seq)


@dataclass
class SimulationResult:
    """What a simulated mission produced."""

    summary: dict[str, Any]
    out_dir: Path | None
    metrics: list[dict[str, Any]] = field(default_factory=list)


class _Sampler:
    """Temperature at vehicle positions from the truth field (static) or the evolving model."""

    def __init__(self, setup: MissionSetup) -> None:
        self.field = setup.field
        self.noise_sd_c = setup.mission.sensor.noise_sd_c
        self.ocean_time = OceanTime(setup)
        self.clamped = False

    def __call__(self, times_s: np.ndarray, lat: np.ndarray, lon: np.ndarray, depth_m: float,
                 rng: np.random.Generator) -> np.ndarray:
        sample = self.field.sample(["temperature"], lat, lon, depth_m, self.ocean_time(times_s))
        if self.ocean_time.evolving and bool(np.any(sample.time_clamped)):
            self.clamped = True
        values = np.asarray(sample.values["temperature"], float)
        if self.noise_sd_c > 0:
            values = values + rng.normal(0.0, self.noise_sd_c, values.shape)
        return values


class Simulation:
    """One simulated mission; :meth:`run` executes it and writes the run folder."""

    def __init__(self, mission: MissionConfig, out_dir: str | Path | None = None, *,
                 overwrite: bool = False,
                 progress: Callable[[float, float], None] | None = None) -> None:
        self.mission = mission
        self.out_dir = None if out_dir is None else Path(out_dir)
        self.overwrite = overwrite
        self.progress = progress
        self.setup = open_mission(mission)
        self.mission = mission = self.setup.mission
        self.field, self.fields, self.fit = self.setup.field, self.setup.fields, self.setup.fit
        self.grid = self.fields.grid
        self.sampler = _Sampler(self.setup)
        self.duration_s = self.setup.duration_s
        # each vehicle's sensor noise and the losses on what it sends: the actor's streams
        self.sensor_rng = {v.name: stream_rng(v.sensor_seed) for v in self.setup.vehicles}
        self.links = {v.name: LinkModel(mission.communication, stream_rng(v.link_seed))
                      for v in self.setup.vehicles}
        self.shared_model = mission.communication.mode == "perfect"
        self.writer: RunWriter | None = None
        self._messages: list[_Message] = []
        self._combined_pending: list[Observation] = []
        self._msg_seq = 0
        self.metrics_rows: list[dict[str, Any]] = []

    # -- set-up -----------------------------------------------------------------------------
    def _build_vehicles(self) -> None:
        grid = self.grid
        new_model = self.setup.model_builder()
        shared = new_model() if self.shared_model else None
        self.combined = shared if shared is not None else new_model()
        self.vehicles: list[_Vehicle] = []
        for v in self.setup.vehicles:
            core = build_core(self.setup, v, model=shared,
                              on_cell=self._cell_recorder(v.name),
                              on_decision=self._decision_recorder)
            east, north = grid.cell_east_north_m(*v.start_cell)
            pos = np.array([float(east), float(north)])
            self.vehicles.append(_Vehicle(
                v.name, core, v.depth_m, v.speed_m_s, pos, pos.copy(), pos.copy(),
                v.start_time_s, v.start_time_s, next_sample_s=v.start_time_s,
                next_track_s=v.start_time_s,
            ))

    def _cell_recorder(self, vehicle: str) -> Callable[[ClosedCell], None]:
        def record(closed: ClosedCell) -> None:
            o = closed.observation
            if not self.shared_model:
                self._combined_pending.append(o)
            if self.writer is not None:
                self.writer.add_cell(o.time_s, vehicle, o.sample_id, o.cell[0], o.cell[1],
                                     o.value_c, o.noise_var_c2, closed.n_samples)
        return record

    def _decision_recorder(self, record: dict[str, Any]) -> None:
        if self.writer is not None:
            self.writer.add_decision(record)

    # -- kinematics and sampling ------------------------------------------------------------
    def _start_leg(self, veh: _Vehicle, t_s: float, cell: tuple[int, int]) -> None:
        east, north = self.grid.cell_east_north_m(*cell)
        veh.leg_from_m = veh.pos_m.copy()
        veh.leg_to_m = np.array([float(east), float(north)])
        dist = float(np.hypot(*(veh.leg_to_m - veh.leg_from_m)))
        veh.leg_start_s = t_s
        veh.leg_end_s = t_s + dist / veh.speed_m_s

    def _advance(self, veh: _Vehicle, t_end_s: float) -> None:
        """Move ``veh`` along its leg up to ``t_end_s``, sampling and recording on the way."""
        dt = self.mission.sensor.sample_interval_s
        n = int(math.floor((t_end_s - veh.next_sample_s) / dt + 1e-9)) + 1
        if n > 0:
            times = veh.next_sample_s + dt * np.arange(n)
            veh.next_sample_s = float(times[-1] + dt)
            pts = veh.positions_at(times)
            lat, lon = self.grid.east_north_m_to_latlon(pts[:, 0], pts[:, 1])
            values = self.sampler(times, lat, lon, veh.depth_m, self.sensor_rng[veh.name])
            veh.core.add_samples(times, lat, lon, values)
            if self.writer is not None:
                ix, iy = self.grid.cell_of_east_north(pts[:, 0], pts[:, 1])
                for k in range(n):
                    self.writer.add_sample(times[k], veh.name, lat[k], lon[k], veh.depth_m,
                                           pts[k, 0], pts[k, 1], ix[k], iy[k], values[k])
        track_dt = self.mission.output.track_interval_s
        m = int(math.floor((t_end_s - veh.next_track_s) / track_dt + 1e-9)) + 1
        if m > 0:
            times = veh.next_track_s + track_dt * np.arange(m)
            veh.next_track_s = float(times[-1] + track_dt)
            pts = veh.positions_at(times)
            lat, lon = self.grid.east_north_m_to_latlon(pts[:, 0], pts[:, 1])
            for k in range(m):
                veh.core.add_position(times[k], lat[k], lon[k])
                if self.writer is not None:
                    self.writer.add_track(times[k], veh.name, lat[k], lon[k], pts[k, 0],
                                          pts[k, 1], veh.depth_m)
        veh.pos_m = veh.position_at(t_end_s)

    # -- communication ----------------------------------------------------------------------
    def _send(self, veh: _Vehicle, t_s: float) -> None:
        cells = veh.core.take_outbox()
        if len(self.vehicles) < 2:
            return
        pos = (float(veh.pos_m[0]), float(veh.pos_m[1]))
        size = 16 + self.mission.communication.bytes_per_cell * len(cells)
        for other in self.vehicles:
            if other is veh:
                continue
            distance = float(np.hypot(*(other.position_at(t_s) - veh.pos_m)))
            when = self.links[veh.name].delivery_time_s(veh.name, other.name, t_s, size,
                                                        distance)
            if when is None:
                continue
            self._msg_seq += 1
            heapq.heappush(self._messages, _Message(
                when, self._msg_seq, veh.name, other.name, cells, veh.core.target, pos, t_s,
            ))

    def _deliver_until(self, t_s: float) -> None:
        by_name = {v.name: v for v in self.vehicles}
        while self._messages and self._messages[0].deliver_s <= t_s:
            msg = heapq.heappop(self._messages)
            receiver = by_name[msg.receiver].core
            receiver.merge_peer_observations(msg.cells, peer=msg.sender)
            receiver.set_peer_state(msg.sender, msg.sent_s, destination=msg.destination,
                                    position_m=msg.position_m)

    # -- metrics ----------------------------------------------------------------------------
    def _record_metrics(self, t_s: float, snapshot: bool) -> None:
        if self._combined_pending:
            self.combined.assimilate(self._combined_pending)
            self._combined_pending = []
        models: list[tuple[str, Any, int, float]] = []
        sampled_all = np.zeros(self.grid.shape, bool)
        for v in self.vehicles:
            sampled_all |= v.core.visited
        total_distance = float(sum(v.core.stats.distance_m for v in self.vehicles))
        models.append((COMBINED_MODEL, self.combined, int(sampled_all.sum()), total_distance))
        for v in self.vehicles:
            models.append((v.name, v.core.model, int(v.core.visited.sum()),
                           v.core.stats.distance_m))
        cache: dict[int, tuple[np.ndarray, np.ndarray, dict[str, float]]] = {}
        for name, model, cells, distance in models:
            if id(model) not in cache:
                cache[id(model)] = model_metrics(self.fields, model)
            mean, sd, m = cache[id(model)]
            row = metrics_row(t_s, name, m, cells, distance)
            self.metrics_rows.append(row)
            if self.writer is not None:
                self.writer.add_metrics(**row)
                if snapshot:
                    self.writer.add_snapshot(t_s, name, mean, sd)

    # -- the run ----------------------------------------------------------------------------
    def run(self) -> SimulationResult:
        wall0 = time.perf_counter()
        self._build_vehicles()  # before the run folder exists: a bad set-up leaves nothing
        if self.out_dir is not None:
            self.writer = RunWriter(self.out_dir, overwrite=self.overwrite)
        try:
            # The GP's products are small; BLAS threads only contend with each other there.
            with threadpool_limits(limits=1):
                summary = self._run(wall0)
        finally:
            if self.writer is not None:
                self.writer.close()
        if self.writer is not None:
            # Last, so a folder with a summary is a finished run.
            _write_json_atomic(self.writer.path / SUMMARY_FILE, summary)
        return SimulationResult(summary, self.out_dir, self.metrics_rows)

    def _run(self, wall0: float) -> dict[str, Any]:
        mission = self.mission
        if self.writer is not None:
            self.writer.write_config(mission_to_toml(mission))
            self.writer.write_fields(self.grid, self.fields.prior_c, self.fields.truth_c,
                                     self.fields.truth_time_posix_s)
        end_s = self.duration_s
        events: list[tuple[float, int]] = []
        for i, veh in enumerate(self.vehicles):
            events.append((veh.leg_start_s, i))
        heapq.heapify(events)
        started = [False] * len(self.vehicles)
        metrics_dt = mission.output.metrics_interval_s
        snapshot_dt = mission.output.snapshot_interval_s
        next_metrics_s, next_snapshot_s = 0.0, 0.0

        def metrics_until(t_s: float) -> None:
            nonlocal next_metrics_s, next_snapshot_s
            while next_metrics_s <= t_s and next_metrics_s < end_s:
                snap = next_metrics_s >= next_snapshot_s - 1e-9
                self._record_metrics(next_metrics_s, snap)
                if snap:
                    next_snapshot_s += snapshot_dt
                next_metrics_s += metrics_dt

        while events:
            t_s, i = heapq.heappop(events)
            veh = self.vehicles[i]
            t_s = min(t_s, end_s)
            metrics_until(t_s)
            self._deliver_until(t_s)
            if self.progress is not None:
                self.progress(t_s, end_s)
            self._advance(veh, t_s)
            if t_s >= end_s:
                veh.core.close_cell()
                veh.done, veh.stop_reason = True, STOP_MISSION_END
                self._send(veh, t_s)
                continue
            if not started[i]:
                started[i] = True
                wp = veh.core.start(t_s)
            else:
                wp = veh.core.waypoint_reached(t_s)
            if wp is None:
                veh.done = True
                veh.stop_reason = veh.core.stop_reason
                veh.leg_to_m = veh.pos_m.copy()
                self._send(veh, t_s)
                continue
            self._start_leg(veh, t_s, wp.cell)
            veh.core.plan_ahead(t_s)
            self._send(veh, t_s)
            if veh.leg_end_s <= t_s:
                veh.leg_end_s = t_s + 1e-3
            heapq.heappush(events, (veh.leg_end_s, i))
        self._deliver_until(end_s)
        self._record_metrics(end_s, snapshot=True)
        if self.progress is not None:
            self.progress(end_s, end_s)
        return self._summary(time.perf_counter() - wall0)

    def _summary(self, wall_s: float) -> dict[str, Any]:
        rows = self.metrics_rows
        truth, prior, land = self.fields.truth_c, self.fields.prior_c, self.grid.land
        per_vehicle = {v.name: vehicle_summary(v.core, rows, v.stop_reason)
                       for v in self.vehicles}
        sampled: set[tuple[int, int]] = set()
        for v in self.vehicles:
            sampled |= own_cells(v.core)
        return {
            "scenario": self.mission.name,
            "description": self.mission.description,
            "data_file": str(self.mission.data_path()),
            "seed": self.mission.seed,
            "vehicles": [v.name for v in self.vehicles],
            "communication": self.mission.communication.mode,
            "sim_seconds": self.duration_s,
            "wall_seconds": round(wall_s, 3),
            "speedup_vs_real_time": round(self.duration_s / max(wall_s, 1e-9), 1),
            "cells_sampled": len(sampled),
            "distance_m": round(sum(v.core.stats.distance_m for v in self.vehicles), 1),
            "mae_prior": mae_c(truth, prior, land),
            "rmse_prior": rmse_c(truth, prior, land),
            **metrics_summary(rows, COMBINED_MODEL),
            "gp": {"kernel": self.mission.gp.kernel, "variance_c2": self.mission.gp.variance_c2,
                   "range_m": self.mission.gp.range_m,
                   "noise_var_c2": self.mission.gp.noise_var_c2, "fitted": self.fit is not None,
                   **learned_summary(self.combined)},
            "truth_time_clamped": bool(self.fields.truth_time_clamped),
            "sampling_time_clamped": bool(self.sampler.clamped),
            "messages_sent": sum(link.sent for link in self.links.values()),
            "messages_lost": sum(link.lost for link in self.links.values()),
            "per_vehicle": per_vehicle,
        }


def _write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def run_mission(mission: MissionConfig, out_dir: str | Path | None = None, *,
                overwrite: bool = False,
                progress: Callable[[float, float], None] | None = None) -> SimulationResult:
    """Simulate one mission and (when ``out_dir`` is given) write its run folder."""
    return Simulation(mission, out_dir, overwrite=overwrite, progress=progress).run()
