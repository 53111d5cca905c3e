"""The mission runner: one mission assembled once and driven, whatever moves its vehicles.

:class:`MissionRunner` takes an opened mission (:func:`~auvsampler.mission.assembly.open_mission`)
and the vehicles it drives here (all of them in the fast simulator, one in an IMC actor), with
the vehicle side's :class:`~auvsampler.mission.ports.Vehicle`, ``Sensor``, ``Clock``, carrier
and recorders. It builds each vehicle's decision core and peer-sharing policy, starts each
vehicle at its start time, shares on the policy's schedule, records the map metrics every
``metrics_interval_s`` and closes the mission. The vehicle side only reports: fixes, sample
points, arrivals and messages (:meth:`fix`, :meth:`sample_points`, :meth:`arrived`,
:meth:`received`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from auvsampler.agent import (
    SHARE_PERIOD_S,
    ClosedCell,
    DecisionCore,
    PeerChecks,
    PeerSharing,
    ShareCodec,
    relay_after_s,
    share_period_s,
)
from auvsampler.mission.assembly import (
    STOP_MISSION_END,
    MissionSetup,
    VehicleSettings,
    build_core,
    stream_rng,
)
from auvsampler.mission.links import LinkModel
from auvsampler.mission.ports import Carrier, Clock, Recorder, Sensor, Vehicle
from auvsampler.mission.summary import metrics_row, model_metrics
from auvsampler.mission.vehicle_runner import VehicleRunner
from auvsampler.model import MapModel, Observation
from auvsampler.runs import COMBINED_MODEL, ResumeState, restore_core

MetricsSink = Callable[[dict[str, Any], "tuple[np.ndarray, np.ndarray] | None"], None]
"""sink(row, (mean, sd) or None): where a metrics row (and its snapshot) goes."""


class MissionRunner:
    """Builds and drives the decision cores of a mission's vehicles (see the module)."""

    def __init__(self, setup: MissionSetup, local: Sequence[str], *,
                 vehicles: Mapping[str, Vehicle], sensor: Sensor, clock: Clock,
                 carrier: Carrier, recorders: Mapping[str, Recorder],
                 codec: Callable[[VehicleSettings], ShareCodec], metrics_sink: MetricsSink,
                 peers: Mapping[str, Sequence[str]] | None = None,
                 share_base_s: float = SHARE_PERIOD_S, resend_after_s: float = 30.0,
                 silence_s: float = 60.0, combined_map: bool = False,
                 resume: Mapping[str, ResumeState] | None = None) -> None:
        self.setup = setup
        self.clock = clock
        self.metrics_sink = metrics_sink
        comm = setup.mission.communication
        self.share_period_s = share_period_s(comm.mode, comm.surfacing_interval_s,
                                             comm.bytes_per_s, share_base_s)
        relay_s = relay_after_s(self.share_period_s, comm.latency_s,
                                comm.relay_after_periods) if comm.relay else None
        resume = resume or {}
        everyone = [v.name for v in setup.vehicles]
        plausible = setup.plausible_range()
        # vehicles that know the same at the same time share one model (it is the combined map)
        self.shared_model = comm.mode == "perfect" and combined_map and not resume
        new_model = setup.model_builder()
        shared = new_model() if self.shared_model else None
        self.combined: MapModel | None = shared if shared is not None else (
            new_model(map_only=True) if combined_map else None)
        """The map of every vehicle's cells (``combined_map``: the fast simulator's)."""
        self._combined_pending: list[Observation] = []
        self.runners: dict[str, VehicleRunner] = {}
        for name in local:
            settings = setup.vehicle(name)
            recorder = recorders[name]
            state = resume.get(name)
            core = self._core(settings, recorder, shared, state)
            own_peers = tuple(peers[name]) if peers is not None and name in peers else tuple(
                p for p in everyone if p != name)
            sharing = PeerSharing(
                name, own_peers, setup.grid, setup.mission.gp.noise_var_c2,
                LinkModel(comm, stream_rng(settings.link_seed)), codec(settings),
                _sender(carrier, name), resend_after_s=resend_after_s, silence_s=silence_s,
                relay_after_s=relay_s,
                checks=PeerChecks(setup.grid, plausible, frozenset(everyone),
                                  setup.duration_s, self.share_period_s),
                sample_noise_var_c2=setup.mission.gp.sample_noise_var_c2)
            runner = VehicleRunner(setup, settings, core, sharing, vehicles[name], sensor,
                                   recorder)
            if state is not None:
                _resume(runner, state)
            self.runners[name] = runner
        self.metrics_rows: list[dict[str, Any]] = [] if not resume else [
            row for s in resume.values() for row in s.metrics]
        self._next_metrics_s = 0.0
        self._next_snapshot_s = 0.0

    # -- building -----------------------------------------------------------------------------
    def _core(self, settings: VehicleSettings, recorder: Recorder, shared: MapModel | None,
              state: ResumeState | None) -> DecisionCore:
        def on_cell(closed: ClosedCell) -> None:
            recorder.own_cell(closed)
            if self.combined is not None and not self.shared_model:
                self._combined_pending.append(closed.observation)

        if state is None:
            return build_core(self.setup, settings, model=shared, on_cell=on_cell,
                              on_decision=recorder.decision)
        pending = state.pending_waypoint
        core = build_core(self.setup, settings, on_cell=on_cell, on_decision=recorder.decision,
                          start_cell=state.last_reached or pending or settings.start_cell,
                          first_waypoint=pending, first_depth_plan=state.pending_depth_plan,
                          route_offset=state.route_steps_taken,
                          first_sequence=state.next_sequence)
        restore_core(core, state)
        return core

    # -- the schedule -------------------------------------------------------------------------
    def begin(self, t_s: float, next_metrics_s: float = 0.0, next_snapshot_s: float = 0.0,
              start_posix_s: float = 0.0, vehicle_clock_rate: float = 1.0) -> None:
        """The mission (re)starts at mission time ``t_s``: schedule each vehicle's start, its
        share ticks and the metrics. ``start_posix_s`` stamps the messages' times;
        ``vehicle_clock_rate`` (the vehicle clock's seconds per wall second) scales the peer
        checks' clock slack."""
        for name, runner in self.runners.items():
            if runner.sharing is not None:
                runner.sharing.start_posix_s = start_posix_s
                if runner.sharing.checks is not None:
                    runner.sharing.checks.vehicle_clock_rate = vehicle_clock_rate
            start = max(t_s, runner.settings.start_time_s)
            self.clock.call_at(start, self._starter(name, start), (name,))
            self.clock.call_at(t_s, self._ticker(name, t_s), (name,))
        self._next_metrics_s, self._next_snapshot_s = next_metrics_s, next_snapshot_s
        if self._next_metrics_s < self.setup.duration_s:
            self.clock.call_at(self._next_metrics_s, self._metrics_tick, tuple(self.runners))

    def _starter(self, name: str, t_s: float) -> Callable[[], None]:
        def start() -> None:
            runner = self.runners[name]
            t = max(t_s, self.clock.now_s)
            if runner.stop_reason is None and runner.start(t) is not None:
                runner.plan_ahead(t)
        return start

    def _ticker(self, name: str, t_s: float) -> Callable[[], None]:
        def tick() -> None:
            runner = self.runners[name]
            t = max(t_s, self.clock.now_s)  # a clock kept by a vehicle may run on meanwhile
            if t >= self.setup.duration_s:
                return
            runner.share_tick(t)
            # the next tick on the schedule, so that a tick run late does not delay the rest
            period = self.share_period_s
            nxt = t_s + period * (math.floor((t - t_s) / period + 1e-9) + 1)
            if nxt < self.setup.duration_s:
                self.clock.call_at(nxt, self._ticker(name, nxt), (name,), exact=False)
        return tick

    def _metrics_tick(self) -> None:
        t = self._next_metrics_s
        out = self.setup.mission.output
        snapshot = t >= self._next_snapshot_s - 1e-9
        if snapshot:
            self._next_snapshot_s = (math.floor(t / out.snapshot_interval_s + 1e-9) + 1) * \
                out.snapshot_interval_s
        self.record_metrics(t, snapshot)
        self._next_metrics_s = (math.floor(max(t, self.clock.now_s) / out.metrics_interval_s
                                           + 1e-9) + 1) * out.metrics_interval_s
        if self._next_metrics_s < self.setup.duration_s:
            self.clock.call_at(self._next_metrics_s, self._metrics_tick, tuple(self.runners))

    # -- what the vehicle side reports ----------------------------------------------------------
    def arrived(self, name: str, t_s: float) -> None:
        runner = self.runners[name]
        if runner.arrived(t_s) is not None:
            runner.plan_ahead(t_s)

    def fix(self, name: str, t_s: float, lat_deg: float, lon_deg: float, depth_m: float
            ) -> None:
        self.runners[name].fix(t_s, lat_deg, lon_deg, depth_m)

    def sample_points(self, name: str, times_s: np.ndarray, lat_deg: np.ndarray,
                      lon_deg: np.ndarray, depth_m: np.ndarray) -> None:
        self.runners[name].sample_points(times_s, lat_deg, lon_deg, depth_m)

    def received(self, receiver: str, sender: str, message: Any, t_s: float) -> None:
        self.runners[receiver].received(sender, message, t_s)

    # -- metrics and the end ------------------------------------------------------------------
    def record_metrics(self, t_s: float, snapshot: bool) -> None:
        """One metrics row per model (the combined map first, when there is one)."""
        if self._combined_pending:
            assert self.combined is not None  # cells wait only for a combined map
            self.combined.assimilate(self._combined_pending)
            self._combined_pending = []
        models: list[tuple[str, MapModel, int, float]] = []
        cores = [r.core for r in self.runners.values()]
        if self.combined is not None:
            sampled = np.zeros(self.setup.grid.shape, bool)
            for c in cores:
                sampled |= c.visited
            models.append((COMBINED_MODEL, self.combined, int(sampled.sum()),
                           float(sum(c.distance_m for c in cores))))
        for c in cores:
            models.append((c.name, c.model, int(c.visited.sum()), c.distance_m))
        cache: dict[int, tuple[np.ndarray, np.ndarray, dict[str, float]]] = {}
        for name, model, cells, distance in models:
            if id(model) not in cache:
                model.set_time(t_s)  # the map as it stands at the row's time (ageing)
                cache[id(model)] = model_metrics(
                    self.setup.fields, model, self.setup.features,
                    hotspot_fraction=self.setup.mission.metrics.hotspot_fraction)
            mean, sd, m = cache[id(model)]
            row = metrics_row(t_s, name, m, cells, distance)
            self.metrics_rows.append(row)
            self.metrics_sink(row, (mean, sd) if snapshot else None)

    def finish(self, t_s: float, reason: str = STOP_MISSION_END) -> None:
        """Close every vehicle's open cell and share it (before the last metrics); a vehicle
        still under way stops for ``reason``."""
        for runner in self.runners.values():
            runner.stopped(reason)
            runner.finish(t_s)

    @property
    def messages_sent(self) -> int:
        return sum(r.sharing.messages_sent for r in self.runners.values() if r.sharing)

    @property
    def messages_lost(self) -> int:
        return sum(r.sharing.messages_lost for r in self.runners.values() if r.sharing)

    @property
    def bytes_sent(self) -> int:
        return sum(r.sharing.bytes_sent for r in self.runners.values() if r.sharing)

    @property
    def messages_out_of_range(self) -> int:
        """Messages that reached a vehicle from a sender out of range (not heard)."""
        return sum(r.sharing.out_of_range for r in self.runners.values() if r.sharing)


def _sender(carrier: Carrier, name: str) -> Callable[[str, Any, float], None]:
    def send(peer: str, message: Any, delay_s: float) -> None:
        carrier(name, peer, message, delay_s)
    return send


def _resume(runner: VehicleRunner, state: ResumeState) -> None:
    """Hand a resumed vehicle's sharing and position what its log holds."""
    sharing = runner.sharing
    if sharing is not None:
        sharing.prior_sent, sharing.prior_lost = state.messages_sent, state.messages_lost
        sharing.start_posix_s = state.mission_start_posix_s
        sharing.add_own(state.own_cells)
        for source, cells in state.peer_cells.items():
            sharing.add_received(source, cells)
        if sharing.checks is not None:
            sharing.checks.restore(state.peer_rejects)
    if runner.qc is not None and state.qc_samples:
        times, values, flags, lat, lon = (np.array(c) for c in zip(*state.qc_samples,
                                                                  strict=True))
        runner.qc.resume(times, values, flags, lat, lon)
    if state.tracks:
        last = state.tracks[-1]
        runner.resume_track(float(last["t"]), float(last["lat_deg"]), float(last["lon_deg"]))
