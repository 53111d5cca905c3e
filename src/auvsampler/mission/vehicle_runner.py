"""One vehicle's part of a mission, the same whichever vehicle, sensor and carrier serve it.

:class:`VehicleRunner` holds the vehicle's decision core and its peer-sharing policy and turns
what the vehicle side reports (position fixes, sample points, arrival, messages from peers,
share ticks) into waypoints for the vehicle, requests to the sensor, messages for the carrier
and records. Every input goes through here, in the order the vehicle side gives it, so one
mission decides alike in the fast simulator and over IMC, and a logged mission can be fed
again. Not thread-safe: an actor calls it from one worker thread only.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from auvsampler.agent import (
    FAIL,
    MISSING,
    DecisionCore,
    PeerSharing,
    PeerStatus,
    Received,
    SampleQC,
    ShareFormatError,
    Waypoint,
)
from auvsampler.mission.assembly import (
    FAULT_STREAM,
    MissionSetup,
    VehicleSettings,
    stream_rng,
    stream_seed,
)
from auvsampler.mission.ports import Recorder, Sensor, Vehicle
from auvsampler.mission.sensor_faults import FaultInjector
from auvsampler.model import Observation
from auvsampler.motion import Position, jumped


class VehicleRunner:
    """Drives one vehicle's decision core from its vehicle, sensor and peers."""

    def __init__(self, setup: MissionSetup, settings: VehicleSettings, core: DecisionCore,
                 sharing: PeerSharing | None, vehicle: Vehicle, sensor: Sensor,
                 recorder: Recorder) -> None:
        self.setup = setup
        self.settings = settings
        self.name = settings.name
        self.core = core
        self.sharing = sharing
        self.vehicle = vehicle
        self.sensor = sensor
        self.recorder = recorder
        sensor_config = setup.mission.sensor
        self.noise_sd_c = sensor_config.noise_sd_c
        self.rng = stream_rng(settings.sensor_seed)
        self.faults = None if not sensor_config.faults.any else FaultInjector(
            sensor_config.faults,
            stream_rng(stream_seed(setup.mission.seed, settings.index, FAULT_STREAM)),
            setup.duration_s)
        self.qc = SampleQC(setup.plausible_range()) if sensor_config.qc else None
        self.track_interval_s = setup.mission.output.track_interval_s
        self._fix: tuple[float, float, float, float] | None = None
        """The last fix: lat_deg, lon_deg, depth_m, time_s (:attr:`position`)."""
        self._position: Position | None = None
        self.good_position: tuple[float, float] | None = None
        """The last fix on the grid that was not a jump (where a vehicle is placed back)."""
        self.stop_reason: str | None = None
        self.started = False
        self.current: Waypoint | None = None
        self._next_track_s = -math.inf
        self._last_track: tuple[float, float, float] | None = None

    @property
    def position(self) -> Position | None:
        """The last position fix (None before the first)."""
        if self._position is None and self._fix is not None:
            self._position = Position(*self._fix)
        return self._position

    # -- the vehicle's reports ----------------------------------------------------------------
    def start(self, t: float) -> Waypoint | None:
        """The vehicle sets off: its first waypoint (None: it has nothing to do)."""
        self.started = True
        core = self.core
        from_route = core.route is not None and core.first_waypoint is None
        return self._drive_on(core.start(t), t, from_route=from_route)

    def arrived(self, t: float) -> Waypoint | None:
        """The vehicle reached its current waypoint: the next one (None: it is done)."""
        if self.current is None:
            return None
        extra: dict[str, Any] = {}
        if self.position is not None:
            p = self.position
            east, north = self.setup.grid.latlon_to_east_north_m(p.lat_deg, p.lon_deg)
            ce, cn = self.setup.grid.cell_east_north_m(*self.current.cell)
            extra = {"lat_deg": p.lat_deg, "lon_deg": p.lon_deg,
                     "distance_m": round(math.hypot(float(east) - float(ce),
                                                    float(north) - float(cn)), 2)}
        self.recorder.waypoint("reached", self.current.cell, t, **extra)
        return self._drive_on(self.core.waypoint_reached(t), t,
                              from_route=self.core.route is not None)

    def fix(self, t: float, lat_deg: float, lon_deg: float, depth_m: float) -> None:
        """A position fix; every ``track_interval_s`` it becomes a track point (distance)."""
        self._fix = (lat_deg, lon_deg, depth_m, t)
        self._position = None
        if (t + 1e-9 < self._next_track_s or self.stop_reason is not None
                or t < self.settings.start_time_s - 1e-9):
            return
        dt = self.track_interval_s
        jump = False
        grid = self.setup.grid
        e1, n1 = grid.latlon_to_east_north_m(lat_deg, lon_deg)
        if self._last_track is not None:
            t0, e0, n0 = self._last_track
            moved = math.hypot(float(e1) - e0, float(n1) - n0)
            # a jump (placed or rebooted): no distance travelled is counted for it
            jump = jumped(moved, max(t - t0, dt), self.settings.speed_m_s)
        self._last_track = (t, float(e1), float(n1))
        if not jump:
            ix, iy = grid.cell_of_east_north(e1, n1)  # what cell_of_latlon finds
            if grid.contains((int(ix), int(iy))):
                self.good_position = (lat_deg, lon_deg)
        self._next_track_s = (math.floor(t / dt + 1e-9) + 1) * dt
        self.core.add_position(t, lat_deg, lon_deg, travelled=not jump, east_north_m=(e1, n1))
        self.recorder.track(t, lat_deg, lon_deg, self.core.distance_m, jumped=jump,
                            depth_m=depth_m, east_north_m=(e1, n1))

    def resume_track(self, t: float, lat_deg: float, lon_deg: float) -> None:
        """Carry the track on from a logged last track point (a resumed mission)."""
        east, north = self.setup.grid.latlon_to_east_north_m(lat_deg, lon_deg)
        self._last_track = (t, float(east), float(north))
        self._next_track_s = t + self.track_interval_s
        self.good_position = (lat_deg, lon_deg)

    def sample_points(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                      depth_m: np.ndarray) -> None:
        """Points (with the vehicle's depth at each) where it is due to sample: asked of the
        sensor."""
        if len(times_s) and self.stop_reason is None:
            self.sensor.request(times_s, lat_deg, lon_deg, depth_m, self.measured)

    def measured(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                 depth_m: np.ndarray, values_c: np.ndarray) -> None:
        """The sensor's values (sensor noise and the ``[sensor] faults`` are added here, from
        the vehicle's streams); each is flagged by quality control (``[sensor] qc``), recorded
        with its flag and, unless it failed or has no value, filed in the depth layer of its
        depth (none outside the grid's layers)."""
        values = np.asarray(values_c, float)
        if self.noise_sd_c > 0:
            values = values + self.rng.normal(0.0, self.noise_sd_c, values.shape)
        if self.faults is not None and values.size:
            values = self.faults.apply(np.asarray(times_s, float), values)
        layers = self._layers(np.broadcast_to(np.asarray(depth_m, float), values.shape))
        recorded = layers >= 0
        if self.qc is None:
            recorded &= np.isfinite(values)
        if not recorded.any() or self.stop_reason is not None:
            return
        times, lat, lon, values = (np.asarray(times_s, float)[recorded],
                                   np.asarray(lat_deg)[recorded],
                                   np.asarray(lon_deg)[recorded], values[recorded])
        depths = np.broadcast_to(np.asarray(depth_m, float), recorded.shape)[recorded]
        layers = layers[recorded]
        flags = None if self.qc is None else self.qc.flags(times, values, lat, lon)
        self.recorder.samples(times, lat, lon, values, depths, layers, flags)
        if flags is not None:
            filed = (flags != FAIL) & (flags != MISSING)
            if not filed.all():
                times, lat, lon, values = times[filed], lat[filed], lon[filed], values[filed]
                depths, layers = depths[filed], layers[filed]
            if not times.size:
                return
        self.core.add_samples(times, lat, lon, values,
                              layers=0 if self.setup.grid.n_layers == 1 else layers,
                              depths_m=depths)
        self._share(float(times[-1]), cells_only=True)

    def received(self, peer: str, message: Any, t: float) -> Received | None:
        """A sharing message from ``peer``: its cells and state go to the core."""
        if self.sharing is None:
            return None
        here = None if self._fix is None else (self._fix[0], self._fix[1])
        try:
            got = self.sharing.receive(peer, message, t, here)
        except ShareFormatError as exc:
            self.recorder.event(t, "bad_message", peer=peer, error=str(exc))
            return None
        if got.heard_again:
            self.recorder.event(t, "peer_heard", peer=peer)
        if got.observations:
            self.recorder.peer_cells(got.observations, t, via=peer)
            self.core.merge_peer_observations(got.observations, peer=peer)
        if got.status is not None:
            self._peer_state(peer, got.status, t)
        return got

    def sensor_counts(self) -> dict[str, Any]:
        """Samples per QARTOD outcome and the faults injected (what the summary reports)."""
        out: dict[str, Any] = {}
        if self.qc is not None:
            c = self.qc.counts
            out["qc"] = {"pass": c[1], "suspect": c[3], "fail": c[4], "missing": c[9]}
        if self.faults is not None:
            out["sensor_faults"] = self.faults.summary()
        return out

    def share_tick(self, t: float) -> list[str]:
        """Send every peer its due cells and this vehicle's state; returns peers newly
        silent."""
        self._share(t)
        if self.sharing is None:
            return []
        silent = self.sharing.newly_silent(t)
        for peer in silent:
            self.recorder.event(t, "peer_silent", peer=peer)
        checks = self.sharing.checks
        rejects = None if checks is None else checks.new_since_report()
        if rejects is not None:
            # at most once a share tick: a flood adds up here, not line by line
            self.recorder.event(t, "peer_rejects", rejects=rejects)
        return silent

    def plan_ahead(self, t: float) -> None:
        """Plan the waypoint after the current one while the vehicle drives."""
        self.recorder.given("plan_ahead", t)
        self.core.plan_ahead(t)

    def finish(self, t: float) -> None:
        """The mission ends: close the open cell and share what is new."""
        self.core.close_cell()
        self._share(t)

    def stopped(self, reason: str) -> None:
        """The mission stopped this vehicle (the mission time is over, or an operator)."""
        if self.stop_reason is None:
            self.stop_reason = reason

    # -- internals ----------------------------------------------------------------------------
    def _layers(self, depth_m: np.ndarray) -> np.ndarray:
        """The layer of each depth (-1: a depth the grid's layers do not reach)."""
        grid = self.setup.grid
        if grid.n_layers == 1:
            return np.zeros(depth_m.shape, int)
        return grid.layers_of_depths(depth_m)

    def _drive_on(self, wp: Waypoint | None, t: float, from_route: bool) -> Waypoint | None:
        self.current = wp
        if wp is None:
            self.stop_reason = self.core.stop_reason or "no waypoint"
            self.recorder.event(t, "vehicle_done", reason=self.stop_reason)
            self.vehicle.stop(t)
        else:
            plan = self.core.leg_depth_plan
            self.recorder.waypoint("set", wp.cell, t, from_route=from_route,
                                   **({} if plan is None else plan.record()))
            self.vehicle.go_to(wp, t)
        self._share(t)
        return wp

    def _status(self, t: float) -> PeerStatus:
        assert self.sharing is not None
        p = self._fix
        if p is None:
            return self.sharing.status(t, None, None, 0.0, self.core.target)
        return self.sharing.status(t, p[0], p[1], p[2], self.core.target)

    def _share(self, t: float, cells_only: bool = False) -> None:
        outbox: list[Observation] = self.core.take_outbox()
        if self.sharing is None:
            return
        if outbox:
            self.sharing.add_own(outbox)
        elif cells_only:
            return
        if self.sharing.peers:
            self.sharing.share(t, self._status(t), cells_only=cells_only)

    def _peer_state(self, peer: str, status: PeerStatus, t: float) -> None:
        position = None
        if status.lat_deg is not None and status.lon_deg is not None:
            e, n = self.setup.grid.latlon_to_east_north_m(status.lat_deg, status.lon_deg)
            position = (float(e), float(n))
        self.recorder.given("peer_state", t, peer=peer,
                            destination=None if status.destination is None
                            else list(status.destination),
                            position_m=None if position is None else list(position))
        self.core.set_peer_state(peer, t, destination=status.destination, position_m=position)
