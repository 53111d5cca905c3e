"""What comes in to an IMC actor while its mission runs, handed to the mission runner.

The runner (decision core, GP, planner, sharing policy) runs in the actor's single worker
thread, every call in the order it came, while the event loop keeps serving messages.
:class:`ActorInputs` queues the runner's calls (:meth:`~ActorInputs.work`) and turns what the
vehicle side reports into them: a position into a fix and the sample points due (once a second
of vehicle time, at the EstimatedState position and depth), an arrival, a peer's HistoricData,
the ocean server's values. Reports count only while the mission runs (``accepting``). They come
in over :class:`ActorLink`, which also hands the vehicle's plan events to its
:class:`~auvsampler.vehicles.imc.vehicle.ImcVehicle`.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from typing import Any

import imcpy
import numpy as np
from imcpy.decorators import Subscribe

from auvsampler.imc import ANY_ENTITY, BROADCAST_ID, FollowRefSession, LinkConfig, VehicleLink
from auvsampler.mission import LinkModel, MissionRunner, VehicleRunner
from auvsampler.motion import Position
from auvsampler.vehicles.imc import ImcCarrier, ImcVehicle, MissionClock, SampleTimer

logger = logging.getLogger("auvsampler.actor")

MAX_PENDING_PEER_MESSAGES = 64
"""Peers' messages queued for the worker at most; more are dropped (``queue_full``): a flood
cannot fill the actor's memory or delay its own work for long."""


class ActorInputs:
    """The runner's calls of vehicle ``name`` over ``link`` (see the module); ``stopped``
    tells when the vehicle takes no more fixes (it is done, or the mission ends)."""

    def __init__(self, link: VehicleLink, name: str, carrier: ImcCarrier,
                 accepting: Callable[[], bool], stopped: Callable[[], bool]) -> None:
        self.link = link
        self.name = name
        self.carrier = carrier
        self.accepting = accepting
        self.stopped = stopped
        self.runner: MissionRunner | None = None
        """The runner the reports go to (:meth:`bind`); none is taken before."""
        self.own: VehicleRunner | None = None
        """The runner's part for this vehicle, which its fixes, samples and peers' messages go
        to directly (the mission runner would only pass them on by name)."""
        self.clock: MissionClock | None = None
        self.timer: SampleTimer | None = None
        self.start_time_s = 0.0
        self._pending_peer_messages = 0
        self._dropped: Counter = Counter()
        """Peers' messages dropped since the last one queued, per peer."""

    def bind(self, runner: MissionRunner) -> None:
        """Hand the reports to ``runner`` from now on. Late by necessity: the link needs these
        inputs before it starts, while the runner (its models take seconds) is built in the
        worker once the link runs, and its sensor answers through :meth:`answer`."""
        self.runner = runner
        self.own = runner.runners[self.name]

    def begin(self, clock: MissionClock, timer: SampleTimer, start_time_s: float) -> None:
        """The mission (re)starts on ``clock``: fixes and samples from ``start_time_s`` on."""
        self.clock, self.timer, self.start_time_s = clock, timer, start_time_s

    def work(self, fn: Callable[..., Any], *args: Any,
             then: Callable[[Any], None] | None = None) -> None:
        """Queue a runner call in the worker (in order) and hand its result to ``then``."""

        async def job() -> None:
            try:
                result = await self.link.run_blocking(fn, *args)
            except Exception:
                logger.exception("%s: %s failed", self.link.system_name,
                                 getattr(fn, "__name__", fn))
                result = None
            if then is not None:
                then(result)

        self.link.spawn(job(), getattr(fn, "__name__", "work"))

    def set_link_model(self, model: LinkModel) -> None:
        """Apply another link model to what the vehicle sends from now on (thread-safe)."""

        def _swap() -> None:
            if self.own is not None:
                sharing = self.own.sharing
                if sharing is not None:
                    sharing.set_link_model(model)

        if self.link.loop is None:
            _swap()
        else:
            self.link.call_threadsafe(self.work, _swap)

    # -- the vehicle side's reports -----------------------------------------------------------
    def answer(self, answer: Callable[..., None], *args: Any) -> None:
        """The ocean server's values (``answer`` hands them to the runner)."""
        if self.accepting():
            self.work(answer, *args)

    def arrived(self, t_s: float, then: Callable[[Any], None]) -> None:
        assert self.runner is not None
        self.work(self.runner.arrived, self.name, t_s, then=then)

    def vehicle_returned(self) -> None:
        """The vehicle is heard again after a silence: no sample is invented for the time it
        was silent (its track is taken up from the first position it reports)."""
        if self.timer is not None:
            self.timer.forget()

    def position(self, position: Position) -> None:
        if not self.accepting() or self.clock is None:
            return
        assert self.timer is not None and self.own is not None
        t = self.clock.mission_s(position.time_s)
        if self.stopped():
            return
        if t < self.start_time_s:  # not yet set off: no samples, no track
            return
        points = self.timer.fix(t, position.lat_deg, position.lon_deg, position.depth_m)
        if not points:
            return
        own = self.own
        lat, lon, depth = position.lat_deg, position.lon_deg, position.depth_m
        times = np.array([p.time_s for p in points])
        plat = np.array([p.lat_deg for p in points])
        plon = np.array([p.lon_deg for p in points])
        pdepth = np.array([p.depth_m for p in points])

        def report() -> None:
            own.fix(t, lat, lon, depth)
            own.sample_points(times, plat, plon, pdepth)

        self.work(report)

    def historic_data(self, msg: imcpy.HistoricData) -> None:
        if not self.accepting() or self.own is None:
            return
        peer = self.carrier.peer_of(msg.src)
        if peer is None:
            return
        if self._pending_peer_messages >= MAX_PENDING_PEER_MESSAGES:
            self._dropped[peer] += 1
            return
        self._pending_peer_messages += 1
        dropped, self._dropped = self._dropped, Counter()
        t = self.clock.now_s if self.clock is not None else 0.0
        self.work(self._received, peer, msg, t, dropped, then=self._peer_message_done)

    def _received(self, peer: str, msg: imcpy.HistoricData, t: float, dropped: Counter
                  ) -> None:
        """In the worker: count what was dropped before ``msg``, then hand it to the runner."""
        assert self.own is not None
        sharing = self.own.sharing
        if dropped and sharing is not None and sharing.checks is not None:
            for who, n in dropped.items():
                sharing.checks.count(who, "queue_full", n)
        self.own.received(peer, msg, t)

    def _peer_message_done(self, _: object) -> None:
        self._pending_peer_messages -= 1


class ActorLink(VehicleLink):
    """The vehicle link of an actor: positions and the peers' HistoricData go to its
    :class:`ActorInputs`, the vehicle's plan events to its vehicle port (both attached before
    the link starts)."""

    def __init__(self, config: LinkConfig, vehicle_name: str, *,
                 on_namesake_heard: Callable[[list[int]], None] | None = None) -> None:
        super().__init__(config, vehicle_name, reference_resend_s=1.0, start_retry_s=3.0)
        self.port: ImcVehicle | None = None
        self.inputs: ActorInputs | None = None
        self.namesake_ports: list[int] = []
        """IMC ports of other actors of this vehicle (same name and id) heard so far."""
        self.on_namesake_heard = on_namesake_heard
        """Told the IMC ports of another actor of this vehicle, once per port."""

    def attach(self, port: ImcVehicle, inputs: ActorInputs) -> None:
        """Hand positions, plan events and peers' messages to ``port`` and ``inputs`` (before
        the link starts). Late by necessity: both are built on this link (they send and wait
        through it), so the link is built first and joined to them here."""
        self.port, self.inputs = port, inputs

    def on_namesake(self, imc_ports: list[int]) -> None:
        """A second actor of this vehicle: answer it with our Announce at once (so it learns
        of us before it drives the vehicle), and tell the actor, once per process."""
        new = [p for p in imc_ports if p not in self.namesake_ports]
        if not new:
            return
        self.namesake_ports.extend(new)
        logger.info("%s: another actor of this vehicle announces itself on IMC port %s",
                    self.system_name, ", ".join(map(str, new)))
        announce = self._build_announce()
        self._stamp(announce, BROADCAST_ID, ANY_ENTITY, True)
        self._sendto(imcpy.Packet.serialize(announce), [("127.0.0.1", p) for p in new])
        if self.on_namesake_heard is not None:
            self.on_namesake_heard(new)

    def on_position(self, position: Position) -> None:
        if self.inputs is not None:
            if self.port is not None and self.port.silent:
                self.inputs.vehicle_returned()
            self.inputs.position(position)  # before the port: the mission clock takes it
        if self.port is not None:
            self.port.on_position(position)

    def on_plan_active(self, session: FollowRefSession) -> None:
        if self.port is not None:
            self.port.on_plan_active(session)

    def on_plan_ended(self, session: FollowRefSession) -> None:
        if self.port is not None:
            self.port.on_plan_ended(session)

    def on_follow_ref_state(self, msg: imcpy.FollowRefState) -> None:
        if self.port is not None:
            self.port.on_follow_ref_state(msg)

    def on_plan_control(self, msg: imcpy.PlanControl) -> None:
        if self.port is not None:
            self.port.on_plan_control(msg)

    @Subscribe(imcpy.HistoricData)
    def _recv_historic_data(self, msg: imcpy.HistoricData) -> None:
        if self.inputs is not None:
            self.inputs.historic_data(msg)
