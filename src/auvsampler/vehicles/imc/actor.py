"""The IMC actor: one vehicle's decision core driving DUNE (or ``vehicle-sim``) over IMC.

One actor per vehicle (``auvsampler run --vehicle NAME``). It is an imcpy actor on loopback
with its own IMC id and name (``auvsampler-<vehicle>``), announcing itself and sending
Heartbeats, bound to its vehicle by name (:class:`~auvsampler.imc.link.VehicleLink`).

What it does, all from one event loop that never blocks (the decision core, its GP and planner
run in the actor's single worker thread, in order):

- optionally places a simulated vehicle at its start cell (GpsFix MANUAL_INPUT), then starts a
  FollowReference plan and streams References: the current waypoint is re-sent every second of
  vehicle time, the next one goes out when FollowRefState reports the current one reached; the
  core plans that next waypoint as soon as the vehicle sets off (plan-ahead);
- samples the ocean server at the EstimatedState position once a second of vehicle time and
  feeds the core; shares its cells, destination and position with its peers over IMC
  (:mod:`~auvsampler.imc.peer_codec`), through the mission's link model;
- recovers by itself: a failed or timed-out plan is restarted from where the vehicle is, a
  vehicle that went away is waited for (and re-placed if it came back elsewhere), an ocean
  server that went away is retried while driving on, a silent peer is done without;
- logs every sample, cell and decision as it happens (:mod:`~auvsampler.runs.sample_log`,
  the file ``agent-<vehicle>.log`` in the run folder) and all IMC traffic as LSF; a killed
  actor resumes from its log (``resume=True``);
- at the end (mission time = vehicle time reaches the duration, or SIGINT/SIGTERM) sends a
  final Reference with MANDONE and a PlanControl STOP, and completes the run folder
  (``config.toml``, fields, samples, cells, tracks, decisions, metrics, snapshots and
  ``summary.json`` with the keys ``auvsampler sim`` writes).

One run folder per actor; cells received from peers appear in its ``cells.csv`` under the
peer's name, and its metrics describe its onboard model (own and peers' cells).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import imcpy
import numpy as np
from imcpy.decorators import Subscribe

from auvsampler.agent.core import DecisionCore, Waypoint
from auvsampler.agent.peer_exchange import PeerStatus
from auvsampler.imc.link import LinkConfig, SessionPhase, VehicleLink
from auvsampler.imc.messages import BROADCAST_ID, distance_m, wants_next_reference
from auvsampler.imc.peer_codec import ShareFormatError
from auvsampler.imc.peer_sharing import PeerSharing
from auvsampler.mission.assembly import STOP_MISSION_END, stream_rng
from auvsampler.mission.config import ConfigError, MissionConfig, mission_to_toml
from auvsampler.mission.links import LinkModel
from auvsampler.mission.ocean_time import OceanTime
from auvsampler.model import Observation
from auvsampler.runs.sample_log import SampleLog, read_log
from auvsampler.runs.writer import RunWriter
from auvsampler.vehicles.imc.ocean import OceanSampler
from auvsampler.vehicles.imc.record import ActorRecorder, read_snapshots
from auvsampler.vehicles.imc.resume import ResumeState, restore_core, resume_state
from auvsampler.vehicles.imc.setup import (
    VehicleMission,
    build_core,
    metrics_row,
    mission_summary,
    prepare_vehicle_mission,
)
from auvsampler.vehicles.imc.timing import MissionClock, SamplePoint, SampleTimer

logger = logging.getLogger("auvsampler.actor")

LSF_RECEIVED = (
    "Announce", "Heartbeat", "EntityList", "EstimatedState", "FollowRefState", "VehicleState",
    "PlanControl", "PlanControlState", "PathControlState", "GpsFix", "HistoricData",
    "LogBookEntry",
)
"""Received messages kept in the LSF log (DUNE's high-rate sensor traffic is left out)."""
STATE_MESSAGE_BYTES = 130
"""About the size of a HistoricData holding only a vehicle's state."""
REPLACE_DISTANCE_M = 1000.0
"""With --place, a vehicle found this far from where it was is placed back (it rebooted)."""


def actor_system_name(vehicle: str) -> str:
    """The IMC system name of a vehicle's actor."""
    return f"auvsampler-{vehicle}"


def log_file(out_dir: Path, vehicle: str) -> Path:
    """Where a vehicle's actor keeps its log in its run folder."""
    return Path(out_dir) / f"agent-{vehicle}.log"


@dataclass
class ActorSettings:
    """How one actor runs (the command line's options)."""

    mission: MissionConfig
    vehicle: str
    out_dir: Path
    ocean_host: str = "127.0.0.1"
    ocean_port: int = 28813
    peers: tuple[str, ...] | None = None
    """Peer vehicle names; None: every other vehicle of the mission."""
    place: bool = False
    duration_s: float | None = None
    """Mission duration in vehicle seconds; None: the mission's (or the resumed log's)."""
    resume: bool = False
    lsf: bool = True
    followref_timeout_s: float = 30.0
    """FollowReference timeout in vehicle seconds (at least min_timeout_wall_s of wall time)."""
    min_timeout_wall_s: float = 10.0
    share_period_s: float = 5.0
    """Vehicle seconds between state messages to each peer (longer on thin links)."""
    resend_after_s: float = 30.0
    peer_silence_s: float = 60.0
    ocean_timeout_s: float = 2.0
    restart_delay_s: float = 1.0
    place_tolerance_m: float = 10.0
    place_timeout_s: float = 60.0
    tick_s: float = 0.05
    status_period_s: float = 10.0
    """Wall seconds between status records in the log."""


class _ActorLink(VehicleLink):
    """The vehicle link of one actor: hands the vehicle's events and the peers' messages to the
    actor, which uses the link (and does not extend it)."""

    def __init__(self, actor: MissionActor, config: LinkConfig, vehicle: str) -> None:
        super().__init__(config, vehicle, reference_resend_s=1.0, start_retry_s=3.0)
        self._actor = actor

    def on_position(self, position: Any) -> None:
        self._actor.on_position(position)

    def on_plan_ended(self, session: Any) -> None:
        self._actor.on_plan_ended(session)

    def on_follow_ref_state(self, msg: imcpy.FollowRefState) -> None:
        self._actor.on_follow_ref_state(msg)

    def on_plan_control(self, msg: imcpy.PlanControl) -> None:
        self._actor.on_plan_control(msg)

    @Subscribe(imcpy.HistoricData)
    def _recv_historic_data(self, msg: imcpy.HistoricData) -> None:
        self._actor.on_historic_data(msg)


class MissionActor:
    """The actor of one vehicle. ``await run_mission()`` runs a whole mission."""

    def __init__(self, settings: ActorSettings, link: LinkConfig | None = None) -> None:
        mission = settings.mission
        self.vconfig = mission.vehicle(settings.vehicle)
        peers = settings.peers
        if peers is None:
            peers = tuple(v.name for v in mission.vehicles if v.name != settings.vehicle)
        if settings.vehicle in peers:
            raise ConfigError(f"vehicle {settings.vehicle!r} cannot be its own peer")
        self.settings = settings
        self.peer_names = tuple(dict.fromkeys(peers))
        self.out_dir = Path(settings.out_dir)
        self.log_path = log_file(self.out_dir, settings.vehicle)
        link = link if link is not None else LinkConfig(actor_system_name(settings.vehicle))
        if settings.lsf and link.lsf_path is None:
            link = replace(link, lsf_path=str(self._lsf_path(settings)))
        if link.lsf_received is None:
            link = replace(link, lsf_received=LSF_RECEIVED)
        self.link = _ActorLink(self, link, settings.vehicle)
        self.name = settings.vehicle
        self.vm: VehicleMission | None = None
        self.core: DecisionCore | None = None
        self.recorder: ActorRecorder | None = None
        self.resumed: ResumeState | None = None
        self.sharing: PeerSharing | None = None
        self.mission_clock: MissionClock | None = None
        self.metrics_rows: list[dict[str, Any]] = []
        self.plan_restarts = 0
        self.waypoints_reached = 0
        """Waypoints reached so far (all runs of the mission), as the log counts them."""
        self.undeliverable = 0
        self.bad_messages = 0
        self.stop_reason: str | None = None
        self.current: Waypoint | None = None
        self.target: tuple[int, int] | None = None
        self._active = False
        self._finishing = False
        self._held = False
        self._advancing = False
        self._restarting = False
        self._restart_at: float | None = None
        self._session_ref_sent: Any = None
        self._finish_event: asyncio.Event | None = None
        self._mission_task: asyncio.Task[Any] | None = None
        self._loop_thread: threading.Thread | None = None
        self._timer: SampleTimer | None = None
        self._ocean: OceanSampler | None = None
        self._ocean_time: OceanTime | None = None
        self._rng = np.random.default_rng()
        self._next_track_s = 0.0
        self._last_track: tuple[float, float, float] | None = None
        self._next_metrics_s = 0.0
        self._next_snapshot_s = 0.0
        self._metrics_busy = False
        self._next_share_s = 0.0
        self._wall0 = time.monotonic()
        self._last_status_wall = -math.inf
        self._prior_wall_s = 0.0
        self._prior_missing = 0
        self._good_position: tuple[float, float] | None = None
        self._rate_hint = 1.0
        self._signal_count = 0
        self._loaded: tuple[list[dict[str, Any]], ResumeState | None] = ([], None)
        self.link.add_periodic(self._tick, settings.tick_s, "mission-tick")

    # ----------------------------------------------------------------- identity
    @property
    def config(self) -> LinkConfig:
        return self.link.config

    @property
    def system_name(self) -> str:
        return self.link.system_name

    @property
    def imc_id(self) -> int:
        return self.link.imc_id

    @property
    def discovery_port(self) -> int | None:
        return self.link.discovery_port

    # ----------------------------------------------------------------- files
    @staticmethod
    def _lsf_path(settings: ActorSettings) -> Path:
        out = Path(settings.out_dir)
        base = f"imc-{settings.vehicle}"
        if not settings.resume:
            return out / f"{base}.lsf"
        k = 1
        while (out / f"{base}-resume{k}.lsf").exists():
            k += 1
        return out / f"{base}-resume{k}.lsf"

    def _check_out_dir(self) -> None:
        out = self.out_dir
        if out.exists() and not out.is_dir():
            raise ConfigError(f"--out {out} exists and is not a folder")
        if self.settings.resume:
            if not self.log_path.exists():
                raise ConfigError(f"nothing to resume: {self.log_path} does not exist")
        elif out.is_dir() and any(out.iterdir()):
            raise ConfigError(f"run folder {out} is not empty; choose another --out, or "
                              "--resume the mission logged there")
        out.mkdir(parents=True, exist_ok=True)

    # ----------------------------------------------------------------- public control
    @property
    def mission_time_s(self) -> float:
        """Mission seconds (vehicle time) now; 0 before the mission began."""
        return self.mission_clock.now_s if self.mission_clock is not None else 0.0

    @property
    def duration_s(self) -> float:
        """Mission duration in vehicle seconds (NaN until the mission is prepared)."""
        return self.vm.duration_s if self.vm is not None else math.nan

    def request_finish(self, reason: str = "stopped") -> None:
        """End the mission cleanly (thread-safe), as SIGINT does."""
        loop = self.link._loop
        if loop is None or self.link._closed:
            return

        def _set() -> None:
            if self.stop_reason is None:
                self.stop_reason = reason
            if self._finish_event is not None:
                self._finish_event.set()

        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            _set()
        else:
            loop.call_soon_threadsafe(_set)

    def set_link_model(self, model: LinkModel) -> None:
        """Apply another link model to what this actor sends from now on (thread-safe; its
        message counts carry over), e.g. a window of total loss."""

        def _swap() -> None:
            if self.sharing is not None:
                self.sharing.set_link_model(model)

        loop = self.link._loop
        if loop is None or threading.current_thread() is self._loop_thread:
            _swap()
        else:
            loop.call_soon_threadsafe(_swap)

    def abort(self) -> None:
        """Stop at once without the clean end (thread-safe): as if the process died."""
        loop, task = self.link._loop, self._mission_task
        if loop is None or task is None:
            return
        loop.call_soon_threadsafe(task.cancel)

    # ----------------------------------------------------------------- the mission
    async def run_mission(self) -> dict[str, Any] | None:
        """Run the mission to its end; returns the summary (None if it never began)."""
        self._load()  # data, grid and log first: a bad mission leaves no file behind
        self._check_out_dir()
        await self.link.start()
        self._mission_task = asyncio.current_task()
        self._loop_thread = threading.current_thread()
        self._finish_event = asyncio.Event()
        self._wall0 = time.monotonic()
        installed = self._install_signals()
        clean = False
        try:
            await self.link.run_blocking(self._prepare)
            await self._drive()
            summary = await self._finish()
            clean = True
            return summary
        finally:
            loop = asyncio.get_running_loop()
            for sig in installed:
                loop.remove_signal_handler(sig)
            if not clean:
                self._die()
            await self.link.close()

    def _install_signals(self) -> list[int]:
        installed: list[int] = []
        if threading.current_thread() is not threading.main_thread():
            return installed
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, self._on_signal, sig)
                installed.append(sig)
            except (NotImplementedError, RuntimeError):
                pass
        return installed

    def _on_signal(self, sig: int) -> None:
        self._signal_count += 1
        name = signal.Signals(sig).name
        if self._signal_count == 1:
            logger.warning("%s: %s: ending the mission (again to abort)", self.system_name, name)
            self.request_finish(f"interrupted ({name})")
        else:
            logger.warning("%s: %s again: aborting (resume with --resume)", self.system_name,
                           name)
            self.abort()

    def _die(self) -> None:
        """What a crash leaves: files closed where they are, nothing more written."""
        self._active = False
        if self._ocean is not None:
            self._ocean.stop()
        if self.recorder is not None:
            self.recorder.log.close(wait_s=0.0)
            if not self.recorder.writer.closed:
                self.recorder.writer.close()

    # ----------------------------------------------------------------- set-up (worker)
    def _load(self) -> None:
        """Read the log (when resuming) and lay out the mission; writes nothing."""
        s = self.settings
        records = read_log(self.log_path) if s.resume else []
        if s.resume and not records:
            logger.warning("%s: %s is empty; starting the mission afresh", self.system_name,
                           self.log_path)
        state = resume_state(records, self.name) if records else None
        if state is not None and state.ended:
            logger.warning("%s: the logged mission had ended; carrying on", self.system_name)
        duration = s.duration_s if s.duration_s is not None else (
            state.duration_s if state is not None else None)
        self.vm = prepare_vehicle_mission(s.mission, self.name, duration)
        self._loaded = (records, state)

    def _prepare(self) -> None:
        s = self.settings
        records, state = self._loaded
        vm = self.vm
        assert vm is not None
        self._rng = stream_rng(vm.settings.sensor_seed)
        links = LinkModel(vm.mission.communication, stream_rng(vm.settings.link_seed))
        self.sharing = PeerSharing(self.name, self.peer_names, vm.grid, self.imc_id,
                                   self.vconfig.depth_m, vm.mission.gp.noise_var_c2, links,
                                   self._deliver_later, resend_after_s=s.resend_after_s,
                                   silence_s=s.peer_silence_s)
        snapshots = read_snapshots(self.out_dir) if state is not None else []
        log = SampleLog(self.log_path, append=state is not None)
        writer = RunWriter(self.out_dir, overwrite=True, flush_interval_s=0.5,
                           snapshot_interval_s=0.0)
        mission = vm.mission.with_overrides(duration_h=vm.duration_s / 3600.0)
        writer.write_config(mission_to_toml(mission))
        writer.write_fields(vm.grid, vm.fields.prior_c, vm.fields.truth_c,
                            vm.fields.truth_time_posix_s)
        self.recorder = ActorRecorder(log, writer, vm.grid, self.name, self.vconfig.depth_m)
        self._ocean_time = OceanTime(vm)
        if state is None:
            self.core = build_core(vm, on_cell=self.recorder.own_cell,
                                   on_decision=self._record_decision)
            return
        self.resumed = state
        self.recorder.replay(records, snapshots)
        self.plan_restarts = state.plan_restarts
        self.waypoints_reached = state.waypoints_reached
        self._prior_wall_s = state.wall_seconds
        self.sharing.prior_sent, self.sharing.prior_lost = state.messages_sent, \
            state.messages_lost
        self._prior_missing = state.ocean_samples_missing
        self.metrics_rows = list(state.metrics)
        pending = state.pending_waypoint
        start_cell = state.last_reached or pending or self.vconfig.start_cell
        self.core = build_core(vm, on_cell=self.recorder.own_cell,
                               on_decision=self._record_decision, start_cell=start_cell,
                               first_waypoint=pending, route_offset=state.route_steps_taken,
                               first_sequence=state.next_sequence)
        restore_core(self.core, state)
        self.sharing.start_posix_s = state.mission_start_posix_s
        self.sharing.add_own(state.own_cells)
        for source, cells in state.peer_cells.items():
            self.sharing.add_received(source, cells)
        if state.tracks:
            last = state.tracks[-1]
            self._good_position = (float(last["lat_deg"]), float(last["lon_deg"]))

    def _record_decision(self, record: dict[str, Any]) -> None:
        if self.recorder is not None:
            self.recorder.decision(record)

    # ----------------------------------------------------------------- driving
    async def _drive(self) -> None:
        s = self.settings
        if not await self._wait_vehicle():
            return
        assert self.vm is not None and self.link.position is not None
        if s.place:
            if self.resumed is None:
                lat, lon = self.vm.grid.cell_centre_latlon(self.vconfig.start_cell)
                await self._place(lat, lon)
            else:
                await self._place_back_if_moved()
        try:
            await self.link.wait_until(lambda: self.link.vehicle_clock_rate is not None, 5.0,
                                  what="vehicle clock rate")
        except TimeoutError:
            logger.warning("%s: cannot tell the vehicle's clock rate; assuming real time",
                           self.system_name)
        if self._finish_requested():
            return
        self._begin_mission()
        await self._wait_start()
        if self._finish_requested():
            return
        t0 = self.mission_time_s
        wp, target, outbox, from_route = await self.link.run_blocking(self._core_start, t0)
        self._take_cells(outbox)
        if wp is None:
            self._vehicle_done(self.core.stop_reason if self.core else "no waypoint")
        else:
            self._set_waypoint(wp, target, t0, from_route)
            self.link._spawn(self._plan_ahead(t0), "plan-ahead")
            self._begin_session()
        self._share_all(t0)
        assert self._finish_event is not None
        await self._finish_event.wait()

    async def _wait_start(self) -> None:
        """Hold the vehicle until its start time (mission seconds), as the simulator does."""
        assert self.vm is not None
        start_s = self.vm.settings.start_time_s
        while self.mission_time_s < start_s and not self._finish_requested():
            await asyncio.sleep(0.05)

    def _finish_requested(self) -> bool:
        return self._finish_event is not None and self._finish_event.is_set()

    async def _wait_vehicle(self) -> bool:
        """Wait (as long as it takes) for the vehicle; False when finishing was asked first."""
        t_log = time.monotonic() - 12.0  # the first note after 3 s, then every 15 s
        while not self.link.connected:
            if self._finish_requested():
                return False
            if time.monotonic() - t_log > 15.0:
                logger.warning(
                    "%s: waiting for vehicle %r; listening on %s, IMC port %s, discovery port "
                    "%s: start DUNE's %s (./dune -c %s -p Simulation) or `auvsampler "
                    "vehicle-sim --name %s`", self.system_name, self.name, self.link.config.host,
                    self.link.imc_port, self.link.discovery_port, self.name, self.name, self.name)
                t_log = time.monotonic()
            await asyncio.sleep(0.05)
        logger.info("%s: vehicle %s found", self.system_name, self.name)
        return True

    async def _place(self, lat_deg: float, lon_deg: float) -> bool:
        """GpsFix MANUAL_INPUT until the vehicle reports a position there."""
        s = self.settings
        deadline = time.monotonic() + s.place_timeout_s
        while time.monotonic() < deadline and not self._finish_requested():
            if self.link.vehicle is not None:
                self.link.place_vehicle(lat_deg, lon_deg)
            t_sent = time.monotonic()
            while time.monotonic() - t_sent < 5.0:
                pos = self.link.position
                if pos is not None and distance_m(pos.lat_deg, pos.lon_deg, lat_deg,
                                                  lon_deg) < s.place_tolerance_m:
                    self._good_position = (lat_deg, lon_deg)
                    self._event("placed", lat_deg=lat_deg, lon_deg=lon_deg)
                    return True
                await asyncio.sleep(0.05)
        logger.warning("%s: vehicle did not move to %.6f, %.6f within %.0f s", self.system_name,
                       lat_deg, lon_deg, s.place_timeout_s)
        return False

    async def _place_back_if_moved(self) -> None:
        pos, good = self.link.position, self._good_position
        if pos is None or good is None:
            return
        if distance_m(pos.lat_deg, pos.lon_deg, *good) > REPLACE_DISTANCE_M:
            logger.warning("%s: vehicle is %.0f m from where it was; placing it back",
                           self.system_name, distance_m(pos.lat_deg, pos.lon_deg, *good))
            await self._place(*good)

    def _begin_mission(self) -> None:
        assert self.vm is not None and self.link.position is not None and self.recorder is not None
        vm, state = self.vm, self.resumed
        vehicle_now = self.link.position.time_s
        if state is None:
            self.mission_clock = MissionClock(vehicle_now)
            self.recorder.log.write(
                "mission", vehicle=self.name, system=self.system_name, imc_id=self.imc_id,
                mission=vm.mission.name, mission_start_posix_s=vehicle_now,
                duration_s=vm.duration_s, version=1)
            self._next_metrics_s = self._next_snapshot_s = 0.0
        else:
            self.mission_clock = MissionClock(state.mission_start_posix_s,
                                              floor_s=state.last_time_s)
            t = self.mission_clock.mission_s(vehicle_now)
            self.recorder.log.write("resume", t=t, vehicle_posix_s=vehicle_now,
                                    resumes=state.resumes + 1)
            dt, st = vm.mission.output.metrics_interval_s, vm.mission.output.snapshot_interval_s
            last = state.next_metrics_s
            self._next_metrics_s = 0.0 if last is None else (math.floor(last / dt) + 1) * dt
            snaps = [r["time_s"] for r in state.metrics]
            self._next_snapshot_s = 0.0 if not snaps else (math.floor(max(snaps) / st) + 1) * st
        t = self.mission_clock.mission_s(vehicle_now)
        interval = vm.mission.sensor.sample_interval_s
        next_sample = vm.settings.start_time_s if vm.settings.start_time_s > 0 else None
        if state is not None and state.samples:
            next_sample = float(state.samples[-1]["t"]) + interval
        self._timer = SampleTimer(interval, max_speed_m_s=max(5.0, 3 * self.vconfig.speed_m_s),
                                  next_s=next_sample)
        track_dt = vm.mission.output.track_interval_s
        self._next_track_s = math.floor(t / track_dt + 1e-9) * track_dt
        if state is not None and state.tracks:
            last_track = state.tracks[-1]
            self._last_track = (float(last_track["t"]), float(last_track["lat_deg"]),
                                float(last_track["lon_deg"]))
            self._next_track_s = max(self._next_track_s, float(last_track["t"]) + track_dt)
        self._next_share_s = t
        assert self.sharing is not None
        self.sharing.start_posix_s = self.mission_clock.start_posix_s
        self._ocean = OceanSampler(self.settings.ocean_host, self.settings.ocean_port,
                                   self.vconfig.depth_m, self._ocean_time_of,
                                   self._on_ocean_values,
                                   timeout_s=self.settings.ocean_timeout_s,
                                   on_state=self._on_ocean_state)
        self.link._spawn(self._ocean.run(), "ocean")
        self._active = True
        logger.info("%s: mission %s %s at mission time %.0f s (duration %.0f s)",
                    self.system_name, vm.mission.name,
                    "begins" if state is None else "resumes", t, vm.duration_s)

    def _ocean_time_of(self, mission_s: np.ndarray) -> np.ndarray:
        assert self._ocean_time is not None
        return self._ocean_time(mission_s)

    # ----------------------------------------------------------------- plan sessions
    def _timeout_s(self) -> float:
        rate = self.link.vehicle_clock_rate
        if rate is not None and rate >= 1.0:
            self._rate_hint = rate
        return max(self.settings.followref_timeout_s,
                   self._rate_hint * self.settings.min_timeout_wall_s)

    def _begin_session(self) -> None:
        self._session_ref_sent = None
        try:
            self.link.start_follow_reference(f"auvsampler-{self.name}", timeout_s=self._timeout_s())
        except RuntimeError as exc:  # the vehicle vanished meanwhile
            logger.warning("%s: cannot start the plan: %s", self.system_name, exc)
            self._restart_at = time.monotonic() + self.settings.restart_delay_s

    def on_plan_ended(self, session: Any) -> None:
        if (not self._active or self._finishing or session is not self.link.session
                or self.stop_reason is not None):  # ended by us: the vehicle is done
            return
        self._event("plan_ended", outcome=session.outcome, info=session.info)
        logger.warning("%s: plan ended (%s: %s)", self.system_name, session.outcome,
                       session.info)
        if self._held:
            return
        self._restart_at = time.monotonic() + self.settings.restart_delay_s

    def on_plan_control(self, msg: imcpy.PlanControl) -> None:
        # an operator (e.g. Neptus) stopping the vehicle: do not fight it
        pc = imcpy.PlanControl
        if (self._active and not self._finishing and not self._held
                and msg.op == pc.OperationEnum.STOP and msg.type == pc.TypeEnum.SUCCESS
                and msg.dst not in (self.imc_id, BROADCAST_ID)):
            self._held = True
            self._restart_at = None
            self._event("held", by=int(msg.dst))
            logger.warning("%s: system 0x%04X stopped the plan; holding (end the actor to "
                           "finish)", self.system_name, msg.dst)

    async def _restart_plan(self) -> None:
        if self._restarting:
            return
        self._restarting = True
        try:
            self._restart_at = None
            while not self.link.connected:
                if self._finish_requested() or self._finishing:
                    return
                await asyncio.sleep(0.05)
            count = self.link.estimated_states_received
            with contextlib.suppress(TimeoutError):
                await self.link.wait_until(
                    lambda: self.link.estimated_states_received > count, 10.0,
                    what="a fresh EstimatedState")
            if self.settings.place:
                await self._place_back_if_moved()
            if self._finishing or self._held:
                return
            self.plan_restarts += 1
            self._event("plan_restart", count=self.plan_restarts)
            logger.warning("%s: restarting the FollowReference plan (%d)", self.system_name,
                           self.plan_restarts)
            self._begin_session()
        finally:
            self._restarting = False

    def _send_current(self) -> None:
        wp = self.current
        if wp is None:
            return
        try:
            self.link.send_reference(wp.lat_deg, wp.lon_deg, wp.depth_m, wp.speed_m_s)
        except RuntimeError as exc:
            logger.debug("%s: reference not sent: %s", self.system_name, exc)

    def on_follow_ref_state(self, msg: imcpy.FollowRefState) -> None:
        s = self.link.session
        if (not self._active or self._finishing or s is None
                or s.phase is not SessionPhase.FOLLOWING or msg.control_src != self.imc_id):
            return
        if self._session_ref_sent is not s:
            self._session_ref_sent = s
            self._send_current()
            return
        wp, ref = self.current, msg.reference
        if self._advancing or wp is None or ref is None or not wants_next_reference(msg):
            return
        if not (math.isclose(ref.lat, math.radians(wp.lat_deg), abs_tol=1e-9)
                and math.isclose(ref.lon, math.radians(wp.lon_deg), abs_tol=1e-9)):
            return
        self._advancing = True
        self.link._spawn(self._arrive(), "arrive")

    async def _arrive(self) -> None:
        t = self.mission_time_s
        try:
            assert self.current is not None
            pos = self.link.position
            extra = {}
            if pos is not None:
                extra = {"lat_deg": pos.lat_deg, "lon_deg": pos.lon_deg,
                         "distance_m": round(distance_m(pos.lat_deg, pos.lon_deg,
                                                        self.current.lat_deg,
                                                        self.current.lon_deg), 2)}
            self._log_waypoint("reached", self.current.cell, t, **extra)
            self.waypoints_reached += 1
            wp, target, outbox, from_route = await self.link.run_blocking(self._core_reached, t)
            self._take_cells(outbox)
            if self._finishing:
                return
            if wp is None:
                self._vehicle_done(self.core.stop_reason if self.core else "no waypoint")
                return
            self._set_waypoint(wp, target, t, from_route=from_route)
            self._send_current()
            self._share_all(t)
        finally:
            self._advancing = False
        await self._plan_ahead(t)

    def _vehicle_done(self, reason: str) -> None:
        """The core has no next waypoint: end the plan and stop sampling; the actor stays until
        the mission ends, still merging its peers' cells (as a finished vehicle in ``sim``)."""
        self.stop_reason = reason
        self._held = True
        self._restart_at = None
        self.current = None
        self._event("vehicle_done", reason=reason)
        logger.warning("%s: the vehicle is done (%s); waiting for the mission to end",
                       self.system_name, reason)
        self.link._spawn(self._end_plan(), "end-plan")

    async def _plan_ahead(self, t: float) -> None:
        assert self.core is not None
        await self.link.run_blocking(self.core.plan_ahead, t)

    def _set_waypoint(self, wp: Waypoint, target: Any, t: float, from_route: bool) -> None:
        self.current = wp
        self.target = target
        self._log_waypoint("set", wp.cell, t, from_route=from_route)

    def _log_waypoint(self, event: str, cell: tuple[int, int], t: float, **extra: Any) -> None:
        if self.recorder is not None:
            self.recorder.log.write("waypoint", t=round(t, 3), event=event, cell=list(cell),
                                    **extra)

    # ----------------------------------------------------------------- core calls (worker)
    def _core_start(self, t: float) -> tuple[Waypoint | None, Any, list[Observation], bool]:
        core = self.core
        assert core is not None
        from_route = core.route is not None and core.first_waypoint is None
        wp = core.start(t)
        return wp, core.target, core.take_outbox(), from_route

    def _core_reached(self, t: float) -> tuple[Waypoint | None, Any, list[Observation], bool]:
        core = self.core
        assert core is not None
        wp = core.waypoint_reached(t)
        return wp, core.target, core.take_outbox(), core.route is not None

    def _core_samples(self, times: np.ndarray, lat: np.ndarray, lon: np.ndarray,
                      values: np.ndarray) -> list[Observation]:
        core = self.core
        assert core is not None
        core.add_samples(times, lat, lon, values)
        return core.take_outbox()

    def _core_track(self, t: float, lat: float, lon: float, jumped: bool) -> float:
        core = self.core
        assert core is not None
        core.add_position(t, lat, lon, travelled=not jumped)
        return core.stats.distance_m

    def _core_merge(self, peer: str, observations: list[Observation],
                    status: PeerStatus | None, t: float) -> None:
        core = self.core
        assert core is not None and self.vm is not None
        if observations:
            core.merge_peer_observations(observations, peer=peer)
        if status is not None:
            position = None
            if status.lat_deg is not None and status.lon_deg is not None:
                e, n = self.vm.grid.latlon_to_east_north_m(status.lat_deg, status.lon_deg)
                position = (float(e), float(n))
            core.set_peer_state(peer, t, destination=status.destination, position_m=position)

    def _core_metrics(self, t: float, snapshot: bool
                      ) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray] | None]:
        core, vm = self.core, self.vm
        assert core is not None and vm is not None
        row, mean, sd = metrics_row(vm, core.model, t, self.name, int(core.visited.sum()),
                                    core.stats.distance_m)
        return row, ((mean, sd) if snapshot else None)

    def _core_close(self) -> list[Observation]:
        core = self.core
        assert core is not None
        core.close_cell()
        return core.take_outbox()

    # ----------------------------------------------------------------- worker plumbing
    def _work(self, fn: Callable[..., Any], *args: Any,
              then: Callable[[Any], None] | None = None) -> None:
        """Queue a core call in the worker (in order) and hand its result to ``then``."""

        async def job() -> None:
            try:
                result = await self.link.run_blocking(fn, *args)
            except Exception:
                logger.exception("%s: %s failed", self.system_name,
                                 getattr(fn, "__name__", fn))
                return
            if then is not None:
                then(result)

        self.link._spawn(job(), getattr(fn, "__name__", "work"))

    # ----------------------------------------------------------------- positions, samples
    def on_position(self, position: Any) -> None:
        if not self._active or self.mission_clock is None:
            return
        assert self.vm is not None and self._timer is not None and self.recorder is not None
        t = self.mission_clock.mission_s(position.time_s)
        if self.stop_reason is not None:  # the vehicle is done (or the mission ends)
            return
        if t < self.vm.settings.start_time_s:  # not yet set off: no samples, no track
            return
        points = self._timer.fix(t, position.lat_deg, position.lon_deg)
        if points and self._ocean is not None and not self._finishing:
            self._ocean.submit(points)
        if t + 1e-9 >= self._next_track_s and not self._finishing:
            dt = self.vm.mission.output.track_interval_s
            jumped = False
            if self._last_track is not None:
                t0, lat0, lon0 = self._last_track
                moved = distance_m(lat0, lon0, position.lat_deg, position.lon_deg)
                jumped = moved > 3.0 * max(t - t0, dt) * max(self.vconfig.speed_m_s, 1.0) + 50
            self._last_track = (t, position.lat_deg, position.lon_deg)
            if not jumped and self.vm.grid.cell_of_latlon(position.lat_deg,
                                                          position.lon_deg) is not None:
                self._good_position = (position.lat_deg, position.lon_deg)
            self._next_track_s = (math.floor(t / dt + 1e-9) + 1) * dt
            lat, lon, rec = position.lat_deg, position.lon_deg, self.recorder
            self._work(self._core_track, t, lat, lon, jumped,
                       then=lambda dist: rec.track(t, lat, lon, dist))

    def _on_ocean_values(self, points: Sequence[SamplePoint], values: np.ndarray) -> None:
        if not self._active or self._finishing or self.recorder is None:
            return
        values = np.asarray(values, float)
        noise = self.settings.mission.sensor.noise_sd_c
        if noise > 0:
            values = values + self._rng.normal(0.0, noise, values.shape)
        ok = np.isfinite(values)
        if not ok.any():
            return
        pts = [p for p, good in zip(points, ok, strict=True) if good]
        times = np.array([p.time_s for p in pts])
        lat = np.array([p.lat_deg for p in pts])
        lon = np.array([p.lon_deg for p in pts])
        vals = values[ok]
        self.recorder.samples(times, lat, lon, vals)
        self._work(self._core_samples, times, lat, lon, vals, then=self._take_cells)

    def _on_ocean_state(self, available: bool, info: str) -> None:
        self._event("ocean_back" if available else "ocean_lost", info=info)

    # ----------------------------------------------------------------- sharing
    def _take_cells(self, observations: list[Observation]) -> None:
        if not observations or self.sharing is None:
            return
        self.sharing.add_own(observations)
        if self._active:
            t = self.mission_time_s
            self.sharing.share(t, self._status(t), cells_only=True)

    def _status(self, t: float) -> PeerStatus:
        assert self.sharing is not None
        pos = self.link.position
        if pos is None:
            return self.sharing.status(t, None, None, 0.0, self.target)
        return self.sharing.status(t, pos.lat_deg, pos.lon_deg, pos.depth_m, self.target)

    def _share_all(self, t: float) -> None:
        """Send each peer its due cells and this vehicle's state (through the link model)."""
        if self.sharing is not None and self.peer_names:
            self.sharing.share(t, self._status(t))

    def _deliver_later(self, peer: str, msg: imcpy.HistoricData, delay_s: float) -> None:
        rate = max(self.link.vehicle_clock_rate or self._rate_hint, 1e-3)
        delay_wall_s = delay_s / rate
        if delay_wall_s <= 1e-3 or self.link._loop is None:
            self._deliver(peer, msg)
        else:
            self.link._loop.call_later(delay_wall_s, self._deliver, peer, msg)

    def _deliver(self, peer: str, msg: imcpy.HistoricData) -> None:
        if self.link._closed:
            return
        node = self.link.find_node(actor_system_name(peer))
        if node is None:
            self.undeliverable += 1
            return
        self.link.send_to_system(node, msg)

    def _peer_of(self, src: int) -> str | None:
        for (node_id, sys_name) in list(self.link._nodes):
            if node_id == src:
                for p in self.peer_names:
                    if actor_system_name(p) == sys_name:
                        return p
        return None

    def on_historic_data(self, msg: imcpy.HistoricData) -> None:
        if not self._active or self.sharing is None or self.recorder is None:
            return
        peer = self._peer_of(msg.src)
        if peer is None:
            return
        now = self.mission_time_s
        try:
            got = self.sharing.receive(peer, msg, now)
        except ShareFormatError as exc:
            self.bad_messages += 1
            logger.warning("%s: bad sharing message from %s: %s", self.system_name, peer, exc)
            return
        if got.heard_again:
            self._event("peer_heard", peer=peer)
        if got.observations:
            self.recorder.peer_cells(got.observations, now)
        if got.observations or got.status is not None:
            self._work(self._core_merge, peer, got.observations, got.status, now)

    # ----------------------------------------------------------------- the tick
    def _tick(self) -> None:
        if not self._active or self.mission_clock is None or self.vm is None:
            return
        now = self.mission_clock.now_s
        if (self._restart_at is not None and time.monotonic() >= self._restart_at
                and not self._finishing and not self._held and not self._restarting):
            self._restart_at = None
            self.link._spawn(self._restart_plan(), "restart-plan")
        if self._finishing:
            return
        if now >= self._next_share_s:
            self._next_share_s = now + self._share_period_s()
            self._share_all(now)
        assert self.sharing is not None
        for peer in self.sharing.newly_silent(now):
            self._event("peer_silent", peer=peer)
            logger.warning("%s: peer %s is silent; carrying on alone", self.system_name, peer)
        if (now >= self._next_metrics_s and self._next_metrics_s < self.vm.duration_s
                and not self._metrics_busy):  # the row at the end comes from _finish
            self._record_metrics(self._next_metrics_s)
        if time.monotonic() - self._last_status_wall >= self.settings.status_period_s:
            self._write_status(now)
        if now >= self.vm.duration_s:
            self.request_finish(STOP_MISSION_END)

    def _share_period_s(self) -> float:
        """Vehicle seconds between state messages: ``share_period_s``, but no more often than
        the vehicles surface, and at most a quarter of a thin link's bandwidth."""
        period = self.settings.share_period_s
        comm = self.vm.mission.communication if self.vm is not None else None
        if comm is not None and comm.mode == "link":
            period = max(period, comm.surfacing_interval_s)
            if math.isfinite(comm.bytes_per_s):
                period = max(period, 4.0 * STATE_MESSAGE_BYTES / comm.bytes_per_s)
        return period

    def _record_metrics(self, t: float) -> None:
        assert self.vm is not None
        out = self.vm.mission.output
        snapshot = t >= self._next_snapshot_s - 1e-9
        if snapshot:
            self._next_snapshot_s = (math.floor(t / out.snapshot_interval_s + 1e-9) + 1) * \
                out.snapshot_interval_s
        self._next_metrics_s = (math.floor(max(t, self.mission_time_s) / out.metrics_interval_s
                                           + 1e-9) + 1) * out.metrics_interval_s
        self._metrics_busy = True

        def done(result: tuple[dict[str, Any], Any]) -> None:
            self._metrics_busy = False
            row, snap = result
            if self.recorder is not None and not self.recorder.log.closed:
                self.metrics_rows.append(row)
                self.recorder.metrics(row, snap)

        self._work(self._core_metrics, t, snapshot, then=done)

    def _counters(self) -> dict[str, Any]:
        missing = self._prior_missing + (self._ocean.missing if self._ocean else 0)
        sharing = self.sharing
        return {
            "wall_seconds": round(self._prior_wall_s + time.monotonic() - self._wall0, 3),
            "messages_sent": sharing.messages_sent if sharing else 0,
            "messages_lost": sharing.messages_lost if sharing else 0,
            "ocean_samples_missing": missing,
            "plan_restarts": self.plan_restarts,
        }

    def _write_status(self, t: float) -> None:
        self._last_status_wall = time.monotonic()
        if self.recorder is not None:
            self.recorder.log.write("status", t=round(t, 3), **self._counters())

    def _event(self, what: str, **info: Any) -> None:
        if self.recorder is not None and self.mission_clock is not None:
            self.recorder.event(round(self.mission_time_s, 3), what, **info)

    # ----------------------------------------------------------------- the end
    async def _finish(self) -> dict[str, Any] | None:
        self._finishing = True
        if not self._active or self.mission_clock is None or self.vm is None:
            logger.warning("%s: the mission never began", self.system_name)
            self._die()
            return None
        vm, recorder = self.vm, self.recorder
        assert recorder is not None
        reason = self.stop_reason or STOP_MISSION_END
        t_end = min(self.mission_time_s, vm.duration_s)
        self._take_cells(await self.link.run_blocking(self._core_close))
        self._share_all(t_end)
        await self._end_plan()
        row, snap = await self.link.run_blocking(self._core_metrics, t_end, True)
        self.metrics_rows.append(row)
        recorder.metrics(row, snap)
        summary = await self.link.run_blocking(self._summary, t_end, reason)
        recorder.writer.write_summary(summary)
        self._write_status(t_end)
        recorder.log.write("end", t=round(t_end, 3), reason=reason)
        recorder.writer.close()
        recorder.log.close()
        self._active = False
        if self._ocean is not None:
            self._ocean.stop()
        logger.info("%s: mission ended (%s) at %.0f s", self.system_name, reason, t_end)
        return summary

    async def _end_plan(self) -> None:
        """A final Reference with MANDONE, then PlanControl STOP (each answered or not)."""
        s, pos = self.link.session, self.link.position
        if self.link.vehicle is None:
            return
        if s is not None and s.phase is SessionPhase.FOLLOWING and pos is not None:
            try:
                self.link.send_reference(pos.lat_deg, pos.lon_deg, self.vconfig.depth_m,
                                    self.vconfig.speed_m_s, final=True)
                await self.link.wait_until(lambda: s.phase is SessionPhase.ENDED, 5.0,
                                      what="plan end after MANDONE")
            except (RuntimeError, TimeoutError) as exc:
                logger.warning("%s: %s", self.system_name, exc)
        try:
            req = self.link.stop_plan()
            await self.link.wait_for(imcpy.PlanControl, lambda m: m.request_id == req, 3.0)
        except (RuntimeError, TimeoutError) as exc:
            logger.warning("%s: plan stop: %s", self.system_name, exc)

    def _summary(self, t_end: float, reason: str) -> dict[str, Any]:
        assert self.core is not None and self.vm is not None and self._ocean_time is not None
        counters = self._counters()
        return mission_summary(
            self.vm, self.core, self.metrics_rows, t_end, reason, counters,
            sampling_time_clamped=self._ocean_time.clamped(t_end),
            runner="imc-actor", system_name=self.system_name, imc_id=self.imc_id,
            peers=list(self.peer_names),
            resumes=0 if self.resumed is None else self.resumed.resumes + 1,
            ocean_server=f"{self.settings.ocean_host}:{self.settings.ocean_port}",
            mission_start_posix_s=(self.mission_clock.start_posix_s
                                   if self.mission_clock else None))
