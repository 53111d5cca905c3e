"""The IMC actor: one vehicle's mission runner driving DUNE (or ``vehicle-sim``) over IMC.

One actor per vehicle (``auvsampler run --vehicle NAME``). It is an imcpy actor on loopback
with its own IMC id and name (``auvsampler-<vehicle>``), announcing itself and sending
Heartbeats, bound to its vehicle by name (:class:`~auvsampler.actor.inputs.ActorLink`).
It hands the mission runner (:class:`~auvsampler.mission.runner.MissionRunner`, the one the
fast simulator uses) its IMC vehicle port (:class:`~auvsampler.vehicles.imc.vehicle.ImcVehicle`:
the FollowReference plan), the ocean server as its sensor, the vehicle's clock and HistoricData
over UDP as the carrier to its peers (:class:`~auvsampler.vehicles.imc.carrier.ImcCarrier`).

All from one event loop that never blocks: the runner (decision core, GP, planner, sharing
policy) runs in the actor's single worker thread, every input in the order it came
(:mod:`~auvsampler.actor.inputs`). It recovers by itself (a failed plan is restarted, a
vehicle that went away is waited for, an ocean server that went away is retried, a silent peer
is done without), logs everything as it happens (:mod:`~auvsampler.actor.records`:
``agent-<vehicle>.log``) and all IMC traffic in a log folder Neptus opens (``imc-<vehicle>/``:
:mod:`~auvsampler.imc.log_folder`), and resumes from its log
(``resume=True``). At the end (the mission time is over, or SIGINT or SIGTERM:
:mod:`~auvsampler.actor.control`) it ends the plan and completes the run folder with the
keys ``auvsampler sim`` writes; cells received from peers appear under the peer's name, and its
metrics describe its onboard model (own and peers' cells).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from pathlib import Path
from typing import Any

from auvsampler.actor.control import MissionControl
from auvsampler.actor.inputs import ActorInputs, ActorLink
from auvsampler.actor.memory import release_free_heap
from auvsampler.actor.records import ActorRecords
from auvsampler.actor.settings import (
    LSF_MESSAGES,
    ActorSettings,
    actor_link_config,
    actor_system_name,
    log_file,
    vehicle_log_folders,
)
from auvsampler.actor.start import (
    LISTEN_BEFORE_DRIVING_S,
    grid_reach,
    mission_start,
    vehicle_ready,
    wait_for_start,
)
from auvsampler.child_call import call_apart
from auvsampler.imc import HistoricDataCodec, LinkConfig
from auvsampler.mission import (
    STOP_MISSION_END,
    ConfigError,
    LinkModel,
    MissionRunner,
    MissionSetup,
    OceanTime,
    VehicleSettings,
    open_mission_apart,
    vehicle_mission_summary,
)
from auvsampler.runs import ResumeState, export_run
from auvsampler.vehicles.imc import (
    ImcCarrier,
    ImcVehicle,
    MissionClock,
    OceanSampler,
    OceanServerSensor,
    VehicleClock,
)

logger = logging.getLogger("auvsampler.actor")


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
        self.link = ActorLink(actor_link_config(settings, link), settings.vehicle,
                              on_namesake_heard=self._on_namesake)
        self.name = settings.vehicle
        self.vehicle = ImcVehicle(
            self.link, self.name, depth_m=self.vconfig.depth_m,
            speed_m_s=self.vconfig.speed_m_s, max_pitch_deg=self.vconfig.max_pitch_deg,
            followref_timeout_s=settings.followref_timeout_s,
            min_timeout_wall_s=settings.min_timeout_wall_s,
            restart_delay_s=settings.restart_delay_s, place=settings.place,
            place_tolerance_m=settings.place_tolerance_m,
            place_timeout_s=settings.place_timeout_s, on_arrival=self._on_arrival,
            event=self._event, finishing=self._finishing_or_asked, last_good=self._last_good)
        self.carrier = ImcCarrier(self.link, self.peer_names, actor_system_name)
        self.records = ActorRecords(self.out_dir, self.log_path, self.name)
        self.inputs = ActorInputs(
            self.link, self.name, self.carrier,
            accepting=lambda: self._active and not self._finishing,
            stopped=lambda: self.stop_reason is not None or self.vehicle.done)
        self.link.attach(self.vehicle, self.inputs)
        self.setup: MissionSetup | None = None
        self.vsettings: VehicleSettings | None = None
        self.runner: MissionRunner | None = None
        self.resumed: ResumeState | None = None
        self.mission_clock: MissionClock | None = None
        self.clock = VehicleClock(lambda: self.mission_time_s)
        self.waypoints_reached = 0
        """Waypoints reached so far (all runs of the mission), as the log counts them."""
        self.control = MissionControl(self.link)
        self._active = False
        self._finishing = False
        self._ocean: OceanSampler | None = None
        self._ocean_time: OceanTime | None = None
        self._loaded: tuple[list[dict[str, Any]], ResumeState | None] = ([], None)
        self.refusal: str | None = None
        """Why the mission was not begun, when the actor itself declined to drive the vehicle
        (another actor drives it; the vehicle cannot reach the grid)."""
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
    def imc_log_folder(self) -> Path | None:
        """The IMC log folder of this run (Data.lsf, IMC.xml.gz); None without an LSF log."""
        cfg = self.config
        if cfg.lsf_path is None or not cfg.lsf_compress_at_close:
            return None
        return Path(cfg.lsf_path).parent

    @property
    def core(self) -> Any:
        return None if self.runner is None else self.runner.runners[self.name].core

    @property
    def plan_restarts(self) -> int:
        return self.records.prior_restarts + self.vehicle.plan_restarts

    @property
    def metrics_rows(self) -> list[dict[str, Any]]:
        return [] if self.runner is None else self.runner.metrics_rows

    @property
    def undeliverable(self) -> int:
        """Messages to peers whose actor was not known on the link when they were due."""
        return self.carrier.undeliverable

    # ----------------------------------------------------------------- public control
    @property
    def mission_time_s(self) -> float:
        """Mission seconds (vehicle time) now; 0 before the mission began."""
        return self.mission_clock.now_s if self.mission_clock is not None else 0.0

    @property
    def duration_s(self) -> float:
        """Mission duration in vehicle seconds (NaN until the mission is prepared)."""
        return self.setup.duration_s if self.setup is not None else math.nan

    @property
    def stop_reason(self) -> str | None:
        """Why the mission ends (the first reason asked); None while it runs."""
        return self.control.stop_reason

    def request_finish(self, reason: str = "stopped") -> None:
        """End the mission cleanly (thread-safe), as SIGINT does."""
        self.control.request_finish(reason)

    def set_link_model(self, model: LinkModel) -> None:
        """Apply another link model to what this actor sends from now on (thread-safe; its
        message counts carry over), e.g. a window of total loss."""
        self.inputs.set_link_model(model)

    def abort(self) -> None:
        """Stop at once without the clean end (thread-safe): as if the process died."""
        self.control.abort()

    # ----------------------------------------------------------------- the mission
    async def run_mission(self) -> dict[str, Any] | None:
        """Run the mission to its end; returns the summary (None if it never began)."""
        # data, grid and log first: a bad mission leaves no file behind; on a thread, so that
        # Ctrl-C is answered while the mission is laid out in its child process
        await asyncio.to_thread(self._load)
        self.records.check_out_dir(self.settings.resume)
        folder = self.imc_log_folder
        if folder is not None:
            earlier = vehicle_log_folders(self.out_dir, self.name)
            await asyncio.to_thread(self.records.prepare_imc_log, folder, earlier, LSF_MESSAGES,
                                    self.system_name)
        clean = False
        try:
            await self.link.start()
            self.control.begin()
            self.records.wall0 = time.monotonic()
            self.control.install_signals()
            await self.link.run_blocking(self._prepare, asyncio.get_running_loop())
            await self._drive()
            summary = await self._finish()
            clean = True
            return summary
        finally:
            self.control.remove_signals()
            if not clean:
                self._die()
            await self.link.close()

    def _die(self) -> None:
        """What a crash leaves: files closed where they are, nothing more written."""
        self._active = False
        if self._ocean is not None:
            self._ocean.stop()
        self.records.close_after_crash()

    # ----------------------------------------------------------------- set-up (worker)
    def _load(self) -> None:
        """Read the log (when resuming) and lay out the mission; writes nothing."""
        s = self.settings
        records, state = self.records.read(s.resume, self.system_name)
        duration = s.duration_s if s.duration_s is not None else (
            state.duration_s if state is not None else None)
        s.mission.vehicle(self.name)  # an unknown vehicle is named before the field is opened
        self.setup = open_mission_apart(s.mission, duration)  # no netCDF libraries here
        self.vsettings = self.setup.vehicle(self.name)
        self._loaded = (records, state)

    def _prepare(self, loop: asyncio.AbstractEventLoop) -> None:
        """Open the log and the run folder and build the runner (its models take seconds:
        before the mission clock starts)."""
        records, state = self._loaded
        setup = self.setup
        assert setup is not None
        recorder = self.records.open(setup, self.vconfig.depth_m, records, state)
        self._ocean_time = OceanTime(setup)
        if state is not None:
            self.resumed = state
            self.waypoints_reached = state.waypoints_reached
            if state.tracks:
                last = state.tracks[-1]
                self.vehicle.good_position = (float(last["lat_deg"]), float(last["lon_deg"]))
        s, ocean_time = self.settings, self._ocean_time
        sensor = OceanServerSensor(s.ocean_host, s.ocean_port, ocean_time, loop,
                                   self.inputs.answer, timeout_s=s.ocean_timeout_s,
                                   on_state=self._on_ocean_state)
        self._ocean = sensor.sampler
        self.runner = MissionRunner(
            setup, [self.name], vehicles={self.name: self.vehicle}, sensor=sensor,
            clock=self.clock, carrier=self.carrier, recorders={self.name: recorder},
            codec=lambda v: HistoricDataCodec(setup.grid, self.imc_id,
                                              setup.mission.communication.key_bytes()),
            metrics_sink=recorder.metrics, peers={self.name: self.peer_names},
            share_base_s=s.share_period_s, resend_after_s=s.resend_after_s,
            silence_s=s.peer_silence_s,
            resume=None if self.resumed is None else {self.name: self.resumed})
        self.inputs.bind(self.runner)
        release_free_heap()  # what the start-up freed (file decoding, pre-mission fit)

    # ----------------------------------------------------------------- driving
    async def _drive(self) -> None:
        assert self.setup is not None
        if not await vehicle_ready(self.link, self.vehicle, self.setup, self.vconfig.start_cell,
                                   place=self.settings.place, resumed=self.resumed is not None,
                                   finish_requested=self._finishing_or_refused,
                                   listen_until=self._listen_until):
            return
        start = self.settings.start_posix_s
        if start is not None and self.resumed is None and not await wait_for_start(
                self.link, start, self._finishing_or_refused):
            return
        if not self.settings.place and self.resumed is None and not self._grid_in_reach():
            return
        if self._finishing_or_refused():
            return
        await self._begin_mission()
        await self.control.wait_finish()

    async def _begin_mission(self) -> None:
        assert self.setup is not None and self.vsettings is not None
        assert self.link.position is not None
        setup, state, vehicle_now = self.setup, self.resumed, self.link.position.time_s
        clock_rate = self.link.vehicle_clock_rate or 1.0
        start = mission_start(setup, self.vsettings, state, vehicle_now, self.vconfig.speed_m_s,
                              clock_rate, self.settings.start_posix_s)
        self.mission_clock = start.clock
        self.records.write_start(setup, state, start.t_s, vehicle_now,
                                 start.clock.start_posix_s, self.system_name, self.imc_id)
        self.inputs.begin(start.clock, start.timer, self.vsettings.start_time_s)
        assert self.runner is not None and self._ocean is not None
        self.link.spawn(self._ocean.run(), "ocean")
        self._active = True
        await self.link.run_blocking(self.runner.begin, start.t_s, start.next_metrics_s,
                                     start.next_snapshot_s, start.clock.start_posix_s,
                                     clock_rate)
        logger.info("%s: mission %s %s at mission time %.0f s (duration %.0f s)",
                    self.system_name, setup.mission.name,
                    "begins" if state is None else "resumes", start.t_s, setup.duration_s)

    def _grid_in_reach(self) -> bool:
        """A vehicle not placed (no ``--place``) may start outside the grid and drive in; one
        farther than it can go in the mission is not driven at all."""
        assert self.setup is not None and self.vsettings is not None
        pos = self.link.position
        if pos is None:
            return True
        time_left_s = self.setup.duration_s - self.vsettings.start_time_s
        reach = grid_reach(self.setup, pos.lat_deg, pos.lon_deg, self.vconfig.speed_m_s,
                           time_left_s)
        if reach is None:
            return True
        grid = self.setup.grid
        where = (f"{self.name} is at {pos.lat_deg:.5f}, {pos.lon_deg:.5f}, "
                 f"{reach.distance_m / 1000:,.1f} km from the mission grid (centre "
                 f"{grid.centre_lat_deg:.5f}, {grid.centre_lon_deg:.5f})")
        if reach.reachable:
            logger.warning("%s: %s; it samples once it is inside", self.system_name, where)
            return True
        self.refusal = (f"{where}, farther than it can go in the mission "
                        f"({reach.budget_m / 1000:,.1f} km at {self.vconfig.speed_m_s:g} m/s); "
                        "start it in the grid, or add --place to move a simulated vehicle to "
                        "its start cell")
        return False

    def _last_good(self) -> tuple[float, float] | None:
        """Where the vehicle was last seen on the grid without a jump, else where it was last
        placed (lat, lon deg)."""
        own = None if self.runner is None else self.runner.runners[self.name]
        return (own.good_position if own is not None else None) or self.vehicle.good_position

    def _finishing_or_refused(self) -> bool:
        return self.refusal is not None or self.control.finish_requested()

    def _listen_until(self) -> float:
        """Until when to listen for another actor of the vehicle: from our first Announce."""
        since = self.link.first_announce_s
        return math.inf if since is None else since + LISTEN_BEFORE_DRIVING_S

    def _on_namesake(self, imc_ports: list[int]) -> None:
        """Another actor of this vehicle announced itself: one that has listened
        :data:`LISTEN_BEFORE_DRIVING_S` without hearing another keeps the vehicle, a newer one
        does not begin."""
        other = (f"another `auvsampler run --vehicle {self.name}` ({self.system_name} on IMC "
                 f"port {imc_ports[0]})")
        if self._active or time.monotonic() >= self._listen_until():
            logger.warning("%s: %s has started; this one keeps %s (the other does not begin)",
                           self.system_name, other, self.name)
        elif self.refusal is None:
            self.refusal = (f"{other} already drives {self.name}; stop it first, or give "
                            "another --vehicle")

    def no_samples_reason(self) -> str:
        """Why the vehicle took no sample, in words (for a mission that ended with none)."""
        ocean, s = self._ocean, self.settings
        server = f"the ocean server at {s.ocean_host}:{s.ocean_port}"
        if ocean is None or (ocean.answered == 0 and ocean.missing == 0):
            return "the mission ended before its first sample was due"
        if ocean.answered == 0:
            return (f"{server} never answered ({ocean.missing:,} points missed); start "
                    "`auvsampler oceanserver` there, or give --ocean HOST:PORT")
        if ocean.outside == ocean.answered:
            return (f"{server} had no value at any of the {ocean.answered:,} points the vehicle "
                    "passed (outside its data, or on land)")
        return "no point the vehicle passed was in one of the mission's depth layers"

    # ----------------------------------------------------------------- inputs
    def _on_arrival(self) -> None:
        t = self.mission_time_s
        self.waypoints_reached += 1
        arrival = self.waypoints_reached

        def settled(_: Any) -> None:
            # the next waypoint's go_to has made the vehicle ready for its arrival; this one
            # settled late (its planning ahead took longer than the next leg) must not clear
            # the guard of an arrival reported since
            if self.waypoints_reached == arrival:
                self.vehicle.advancing = False

        self.inputs.arrived(t, then=settled)

    def _on_ocean_state(self, available: bool, info: str) -> None:
        self._event("ocean_back" if available else "ocean_lost", info=info)

    # ----------------------------------------------------------------- the tick
    def _tick(self) -> None:
        if not self._active or self.mission_clock is None or self.setup is None:
            return
        self.vehicle.tick()
        if self._finishing:
            return
        now = self.mission_clock.now_s
        for fn in self.clock.due():
            self.inputs.work(fn)
        if self.records.status_due(self.settings.status_period_s):
            self.records.write_status(now, self._counters())
        if now >= self.setup.duration_s:
            self.request_finish(STOP_MISSION_END)

    def _counters(self) -> dict[str, Any]:
        return self.records.counters(self.runner, self._ocean.missing if self._ocean else 0,
                                     self.plan_restarts)

    def _event(self, what: str, **info: Any) -> None:
        if self.mission_clock is not None:
            self.records.event(self.mission_time_s, what, **info)

    def _finishing_or_asked(self) -> bool:
        return self._finishing or self._finishing_or_refused()

    # ----------------------------------------------------------------- the end
    async def _finish(self) -> dict[str, Any] | None:
        self._finishing = True
        if self._ocean is not None:
            self._ocean.give_up()  # no value is taken from now on: what still waits is missed
        if not self._active or self.mission_clock is None or self.setup is None:
            if self.refusal is None:
                logger.warning("%s: the mission never began", self.system_name)
            self._die()
            return None
        runner = self.runner
        assert runner is not None
        reason = self.stop_reason or STOP_MISSION_END
        t_end = min(self.mission_time_s, self.setup.duration_s)
        await self.link.run_blocking(runner.finish, t_end, reason)
        await self.vehicle.end_plan()
        await self.link.run_blocking(runner.record_metrics, t_end, True)
        summary = await self.link.run_blocking(self._summary, t_end)
        self.records.close(summary, t_end, reason, self._counters())
        self._active = False
        if self._ocean is not None:
            self._ocean.stop()
        await asyncio.to_thread(self._export)
        logger.info("%s: mission ended (%s) at %.0f s", self.system_name, reason, t_end)
        return summary

    def _export(self) -> None:
        """map.nc and samples.nc of the finished run folder, written in a child process (no
        netCDF library loads here); a failure is said, the folder is complete without them."""
        try:
            call_apart(export_run, self.out_dir, what="writing map.nc and samples.nc")
        except (RuntimeError, OSError, ValueError) as exc:
            logger.warning("%s: no map.nc and samples.nc (%s); write them with `auvsampler "
                           "export %s`", self.system_name, exc, self.out_dir)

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
