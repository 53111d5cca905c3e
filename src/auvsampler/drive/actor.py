"""The IMC actor: one vehicle's mission runner driving DUNE (or ``vehicle-sim``) over IMC.

One actor per vehicle (``auvsampler run --vehicle NAME``). It is an imcpy actor on loopback
with its own IMC id and name (``auvsampler-<vehicle>``), announcing itself and sending
Heartbeats, bound to its vehicle by name
(:class:`~auvsampler.imc.vehicle_link.VehicleLink`). It hands the mission runner
(:class:`~auvsampler.mission.runner.MissionRunner`, the one the fast simulator uses) its IMC
vehicle port (:class:`~auvsampler.vehicles.imc.vehicle.ImcVehicle`: the FollowReference
plan), the ocean server as its sensor, the vehicle's clock and HistoricData over UDP as the
carrier to its peers.

All from one event loop that never blocks: the runner (decision core, GP, planner, sharing
policy) runs in the actor's single worker thread, every input in the order it came. Samples
are taken once a second of vehicle time at the EstimatedState position. It recovers by itself
(a failed plan is restarted, a vehicle that went away is waited for, an ocean server that went
away is retried, a silent peer is done without), logs everything as it happens
(:mod:`~auvsampler.runs.sample_log`: ``agent-<vehicle>.log``) and all IMC traffic as LSF, and
resumes from its log (``resume=True``). At the end (the mission time is over, or SIGINT or
SIGTERM) it ends the plan and completes the run folder with the keys ``auvsampler sim``
writes; cells received from peers appear under the peer's name, and its metrics describe its
onboard model (own and peers' cells).
"""

from __future__ import annotations

import asyncio
import logging
import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import imcpy
import numpy as np
from imcpy.decorators import Subscribe

from auvsampler.imc.link_config import LinkConfig
from auvsampler.imc.peer_codec import HistoricDataCodec
from auvsampler.imc.vehicle_link import VehicleLink
from auvsampler.mission.assembly import (
    STOP_MISSION_END,
    MissionSetup,
    VehicleSettings,
    open_mission,
)
from auvsampler.mission.config import ConfigError, MissionConfig, mission_to_toml
from auvsampler.mission.links import LinkModel
from auvsampler.mission.ocean_time import OceanTime
from auvsampler.mission.runner import MissionRunner
from auvsampler.mission.summary import vehicle_mission_summary
from auvsampler.runs.recorder import RunRecorder, read_snapshots
from auvsampler.runs.resume import ResumeState, resume_state
from auvsampler.runs.sample_log import SampleLog, read_log
from auvsampler.runs.writer import RunWriter
from auvsampler.vehicles.imc.ocean import OceanSampler
from auvsampler.vehicles.imc.ports import OceanServerSensor, VehicleClock
from auvsampler.vehicles.imc.timing import MissionClock, SampleTimer
from auvsampler.vehicles.imc.vehicle import ImcVehicle

logger = logging.getLogger("auvsampler.actor")

LSF_RECEIVED = (
    "Announce", "Heartbeat", "EntityList", "EstimatedState", "FollowRefState", "VehicleState",
    "PlanControl", "PlanControlState", "PathControlState", "GpsFix", "HistoricData",
    "LogBookEntry",
)
"""Received messages kept in the LSF log (DUNE's high-rate sensor traffic is left out)."""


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
        self._actor.vehicle.on_plan_ended(session)

    def on_follow_ref_state(self, msg: imcpy.FollowRefState) -> None:
        self._actor.vehicle.on_follow_ref_state(msg)

    def on_plan_control(self, msg: imcpy.PlanControl) -> None:
        self._actor.vehicle.on_plan_control(msg)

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
        self.vehicle = ImcVehicle(
            self.link, self.name, depth_m=self.vconfig.depth_m,
            speed_m_s=self.vconfig.speed_m_s, followref_timeout_s=settings.followref_timeout_s,
            min_timeout_wall_s=settings.min_timeout_wall_s,
            restart_delay_s=settings.restart_delay_s, place=settings.place,
            place_tolerance_m=settings.place_tolerance_m,
            place_timeout_s=settings.place_timeout_s, on_arrival=self._on_arrival,
            event=self._event, finishing=self._finishing_or_asked)
        self.setup: MissionSetup | None = None
        self.vsettings: VehicleSettings | None = None
        self.runner: MissionRunner | None = None
        self.recorder: RunRecorder | None = None
        self.resumed: ResumeState | None = None
        self.mission_clock: MissionClock | None = None
        self.clock = VehicleClock(lambda: self.mission_time_s)
        self.waypoints_reached = 0
        """Waypoints reached so far (all runs of the mission), as the log counts them."""
        self.undeliverable = 0
        self.stop_reason: str | None = None
        self._active = False
        self._finishing = False
        self._finish_event: asyncio.Event | None = None
        self._mission_task: asyncio.Task[Any] | None = None
        self._loop_thread: threading.Thread | None = None
        self._timer: SampleTimer | None = None
        self._ocean: OceanSampler | None = None
        self._ocean_time: OceanTime | None = None
        self._wall0 = time.monotonic()
        self._last_status_wall = -math.inf
        self._prior_wall_s = 0.0
        self._prior_missing = 0
        self._prior_restarts = 0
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

    @property
    def core(self) -> Any:
        return None if self.runner is None else self.runner.runners[self.name].core

    @property
    def plan_restarts(self) -> int:
        return self._prior_restarts + self.vehicle.plan_restarts

    @property
    def metrics_rows(self) -> list[dict[str, Any]]:
        return [] if self.runner is None else self.runner.metrics_rows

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
        return self.setup.duration_s if self.setup is not None else math.nan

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
            if self.runner is not None:
                sharing = self.runner.runners[self.name].sharing
                if sharing is not None:
                    sharing.set_link_model(model)

        loop = self.link._loop
        if loop is None:
            _swap()
        else:
            loop.call_soon_threadsafe(self._work, _swap)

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
            await self.link.run_blocking(self._prepare, asyncio.get_running_loop())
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

    def _die(self) -> None:
        """What a crash leaves: files closed where they are, nothing more written."""
        self._active = False
        if self._ocean is not None:
            self._ocean.stop()
        if self.recorder is not None:
            assert self.recorder.log is not None and self.recorder.writer is not None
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
        s.mission.vehicle(self.name)  # an unknown vehicle is named before the field is opened
        self.setup = open_mission(s.mission, duration)
        self.vsettings = self.setup.vehicle(self.name)
        self._loaded = (records, state)

    def _prepare(self, loop: asyncio.AbstractEventLoop) -> None:
        """Open the log and the run folder and build the runner (its models take seconds:
        before the mission clock starts)."""
        records, state = self._loaded
        setup = self.setup
        assert setup is not None
        snapshots = read_snapshots(self.out_dir) if state is not None else []
        log = SampleLog(self.log_path, append=state is not None)
        writer = RunWriter(self.out_dir, overwrite=True, flush_interval_s=0.5,
                           snapshot_interval_s=0.0)
        mission = setup.mission.with_overrides(duration_h=setup.duration_s / 3600.0)
        writer.write_config(mission_to_toml(mission))
        writer.write_fields(setup.grid, setup.fields.prior_c, setup.fields.truth_c,
                            setup.fields.truth_time_posix_s)
        self.recorder = RunRecorder(writer, setup.grid, self.name, self.vconfig.depth_m, log)
        self._ocean_time = OceanTime(setup)
        if state is not None:
            self.resumed = state
            self.recorder.replay(records, snapshots)
            self.waypoints_reached = state.waypoints_reached
            self._prior_restarts = state.plan_restarts
            self._prior_wall_s = state.wall_seconds
            self._prior_missing = state.ocean_samples_missing
            if state.tracks:
                last = state.tracks[-1]
                self.vehicle.good_position = (float(last["lat_deg"]), float(last["lon_deg"]))
        self._build_runner(loop)

    def _build_runner(self, loop: asyncio.AbstractEventLoop) -> None:
        setup, recorder, s = self.setup, self.recorder, self.settings
        assert setup is not None and recorder is not None and self._ocean_time is not None
        self._ocean = OceanSampler(s.ocean_host, s.ocean_port, self.vconfig.depth_m,
                                   self._ocean_time, lambda points, values: None,
                                   timeout_s=s.ocean_timeout_s, on_state=self._on_ocean_state)
        sensor = OceanServerSensor(self._ocean, loop, self._answer)
        self.runner = MissionRunner(
            setup, [self.name], vehicles={self.name: self.vehicle}, sensor=sensor,
            clock=self.clock, carrier=self._carry, recorders={self.name: recorder},
            codec=lambda v: HistoricDataCodec(setup.grid, self.imc_id, v.depth_m),
            metrics_sink=recorder.metrics, peers={self.name: self.peer_names},
            share_base_s=s.share_period_s, resend_after_s=s.resend_after_s,
            silence_s=s.peer_silence_s,
            resume=None if self.resumed is None else {self.name: self.resumed})
        own = self.runner.runners[self.name]
        self.vehicle.last_good = lambda: own.good_position or self.vehicle.good_position

    # ----------------------------------------------------------------- driving
    async def _drive(self) -> None:
        s = self.settings
        if not await self._wait_vehicle():
            return
        assert self.setup is not None and self.link.position is not None
        if s.place:
            if self.resumed is None:
                lat, lon = self.setup.grid.cell_centre_latlon(self.vconfig.start_cell)
                await self.vehicle.place_at(lat, lon)
            else:
                await self.vehicle.place_back_if_moved()
        try:
            await self.link.wait_until(lambda: self.link.vehicle_clock_rate is not None, 5.0,
                                       what="vehicle clock rate")
        except TimeoutError:
            logger.warning("%s: cannot tell the vehicle's clock rate; assuming real time",
                           self.system_name)
        if self._finish_requested():
            return
        await self._begin_mission()
        assert self._finish_event is not None
        await self._finish_event.wait()

    async def _wait_start(self) -> None:
        """Hold the vehicle until its start time (mission seconds), as the simulator does."""
        assert self.vsettings is not None
        start_s = self.vsettings.start_time_s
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

    async def _begin_mission(self) -> None:
        assert self.setup is not None and self.link.position is not None
        assert self.recorder is not None and self.recorder.log is not None
        setup, state, log = self.setup, self.resumed, self.recorder.log
        vehicle_now = self.link.position.time_s
        next_metrics = next_snapshot = 0.0
        if state is None:
            self.mission_clock = MissionClock(vehicle_now)
            log.write("mission", vehicle=self.name, system=self.system_name, imc_id=self.imc_id,
                      mission=setup.mission.name, mission_start_posix_s=vehicle_now,
                      duration_s=setup.duration_s, version=1)
        else:
            self.mission_clock = MissionClock(state.mission_start_posix_s,
                                              floor_s=state.last_time_s)
            t = self.mission_clock.mission_s(vehicle_now)
            log.write("resume", t=t, vehicle_posix_s=vehicle_now, resumes=state.resumes + 1)
            out = setup.mission.output
            dt, st = out.metrics_interval_s, out.snapshot_interval_s
            last = state.next_metrics_s
            next_metrics = 0.0 if last is None else (math.floor(last / dt) + 1) * dt
            snaps = [r["time_s"] for r in state.metrics]
            next_snapshot = 0.0 if not snaps else (math.floor(max(snaps) / st) + 1) * st
        t = self.mission_clock.mission_s(vehicle_now)
        assert self.vsettings is not None
        interval = setup.mission.sensor.sample_interval_s
        next_sample = self.vsettings.start_time_s if self.vsettings.start_time_s > 0 else None
        if state is not None and state.samples:
            next_sample = float(state.samples[-1]["t"]) + interval
        self._timer = SampleTimer(interval, max_speed_m_s=max(5.0, 3 * self.vconfig.speed_m_s),
                                  next_s=next_sample)
        assert self.runner is not None and self._ocean is not None
        self.link._spawn(self._ocean.run(), "ocean")
        self._active = True
        await self.link.run_blocking(self.runner.begin, t, next_metrics, next_snapshot,
                                     self.mission_clock.start_posix_s)
        logger.info("%s: mission %s %s at mission time %.0f s (duration %.0f s)",
                    self.system_name, setup.mission.name,
                    "begins" if state is None else "resumes", t, setup.duration_s)

    # ----------------------------------------------------------------- worker plumbing
    def _work(self, fn: Callable[..., Any], *args: Any,
              then: Callable[[Any], None] | None = None) -> None:
        """Queue a runner call in the worker (in order) and hand its result to ``then``."""

        async def job() -> None:
            try:
                result = await self.link.run_blocking(fn, *args)
            except Exception:
                logger.exception("%s: %s failed", self.system_name,
                                 getattr(fn, "__name__", fn))
                result = None
            if then is not None:
                then(result)

        self.link._spawn(job(), getattr(fn, "__name__", "work"))

    def _answer(self, answer: Callable[..., None], *args: Any) -> None:
        if self._active and not self._finishing:
            self._work(answer, *args)

    def _on_arrival(self) -> None:
        t = self.mission_time_s
        self.waypoints_reached += 1
        assert self.runner is not None

        def settled(_: Any) -> None:
            self.vehicle.advancing = False

        self._work(self.runner.arrived, self.name, t, then=settled)

    # ----------------------------------------------------------------- positions
    def on_position(self, position: Any) -> None:
        if not self._active or self.mission_clock is None or self._finishing:
            return
        assert self.vsettings is not None and self._timer is not None
        assert self.runner is not None
        t = self.mission_clock.mission_s(position.time_s)
        if self.stop_reason is not None or self.vehicle.done:
            return
        if t < self.vsettings.start_time_s:  # not yet set off: no samples, no track
            return
        points = self._timer.fix(t, position.lat_deg, position.lon_deg)
        if not points:
            return
        runner = self.runner
        lat, lon, depth = position.lat_deg, position.lon_deg, position.depth_m
        times = np.array([p.time_s for p in points])
        plat = np.array([p.lat_deg for p in points])
        plon = np.array([p.lon_deg for p in points])

        def report() -> None:
            runner.fix(self.name, t, lat, lon, depth)
            runner.sample_points(self.name, times, plat, plon)

        self._work(report)

    def _on_ocean_state(self, available: bool, info: str) -> None:
        self._event("ocean_back" if available else "ocean_lost", info=info)

    # ----------------------------------------------------------------- sharing
    def _carry(self, sender: str, receiver: str, msg: imcpy.HistoricData, delay_s: float
               ) -> None:
        """The carrier (called in the worker): HistoricData to the peer's actor over UDP."""
        loop = self.link._loop
        if loop is None or self.link._closed:
            return
        rate = max(self.link.vehicle_clock_rate or 1.0, 1e-3)
        delay_wall_s = delay_s / rate
        if delay_wall_s <= 1e-3:
            loop.call_soon_threadsafe(self._deliver, receiver, msg)
        else:
            loop.call_soon_threadsafe(loop.call_later, delay_wall_s, self._deliver, receiver,
                                      msg)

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
        if not self._active or self.runner is None or self._finishing:
            return
        peer = self._peer_of(msg.src)
        if peer is not None:
            self._work(self.runner.received, self.name, peer, msg, self.mission_time_s)

    # ----------------------------------------------------------------- the tick
    def _tick(self) -> None:
        if not self._active or self.mission_clock is None or self.setup is None:
            return
        self.vehicle.tick()
        if self._finishing:
            return
        now = self.mission_clock.now_s
        for fn in self.clock.due():
            self._work(fn)
        if time.monotonic() - self._last_status_wall >= self.settings.status_period_s:
            self._write_status(now)
        if now >= self.setup.duration_s:
            self.request_finish(STOP_MISSION_END)

    def _counters(self) -> dict[str, Any]:
        missing = self._prior_missing + (self._ocean.missing if self._ocean else 0)
        runner = self.runner
        return {
            "wall_seconds": round(self._prior_wall_s + time.monotonic() - self._wall0, 3),
            "messages_sent": runner.messages_sent if runner else 0,
            "messages_lost": runner.messages_lost if runner else 0,
            "message_bytes_sent": runner.bytes_sent if runner else 0,
            "ocean_samples_missing": missing,
            "plan_restarts": self.plan_restarts,
        }

    def _write_status(self, t: float) -> None:
        self._last_status_wall = time.monotonic()
        if self.recorder is not None and self.recorder.log is not None:
            self.recorder.log.write("status", t=round(t, 3), **self._counters())

    def _event(self, what: str, **info: Any) -> None:
        if self.recorder is not None and self.mission_clock is not None:
            self.recorder.event(round(self.mission_time_s, 3), what, **info)

    def _finishing_or_asked(self) -> bool:
        return self._finishing or self._finish_requested()

    # ----------------------------------------------------------------- the end
    async def _finish(self) -> dict[str, Any] | None:
        self._finishing = True
        if not self._active or self.mission_clock is None or self.setup is None:
            logger.warning("%s: the mission never began", self.system_name)
            self._die()
            return None
        recorder, runner = self.recorder, self.runner
        assert recorder is not None and recorder.log is not None and runner is not None
        assert recorder.writer is not None
        reason = self.stop_reason or STOP_MISSION_END
        t_end = min(self.mission_time_s, self.setup.duration_s)
        await self.link.run_blocking(runner.finish, t_end, reason)
        await self.vehicle.end_plan()
        await self.link.run_blocking(runner.record_metrics, t_end, True)
        summary = await self.link.run_blocking(self._summary, t_end)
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

    def _summary(self, t_end: float) -> dict[str, Any]:
        assert self.runner is not None and self.setup is not None
        assert self._ocean_time is not None
        own = self.runner.runners[self.name]
        return vehicle_mission_summary(
            self.setup, own.core, self.runner.metrics_rows, t_end,
            own.stop_reason or STOP_MISSION_END, self._counters(),
            sampling_time_clamped=self._ocean_time.clamped(t_end),
            runner="imc-actor", system_name=self.system_name, imc_id=self.imc_id,
            peers=list(self.peer_names),
            resumes=0 if self.resumed is None else self.resumed.resumes + 1,
            ocean_server=f"{self.settings.ocean_host}:{self.settings.ocean_port}",
            mission_start_posix_s=(self.mission_clock.start_posix_s
                                   if self.mission_clock else None))
