"""A vehicle driven over IMC: the mission runner's vehicle port for DUNE and ``vehicle-sim``.

:class:`ImcVehicle` turns waypoints into a FollowReference plan: the first waypoint starts the
plan, each next one is streamed as a Reference (the link re-sends the current one every second
of vehicle time), and FollowRefState saying the current one is reached is the arrival it
reports (``on_arrival(mission_time_s)``). Each Reference holds the depth to fly to (DesiredZ in
DEPTH units). A yo-yo leg is a sequence of References: one at each turn point of the profile
(:func:`~auvsampler.depth_profile.leg_profile`) with its turn depth, the next sent once
the vehicle is near the current one horizontally and vertically (XY_NEAR and Z_NEAR), and the
waypoint last. It restarts a plan that failed or timed out, from
where the vehicle is (placing a simulated vehicle back when it rebooted elsewhere), holds when
an operator stops the plan, and ends the plan with a final MANDONE Reference and a STOP.
All its methods run on the actor's event loop; :meth:`go_to` and :meth:`stop` may be called
from any thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Callable
from typing import Any

import imcpy

from auvsampler.agent import Waypoint
from auvsampler.depth_profile import leg_profile
from auvsampler.imc import (
    BROADCAST_ID,
    FollowRefSession,
    SessionPhase,
    VehicleLink,
    distance_m,
    wants_next_reference,
)

logger = logging.getLogger("auvsampler.actor")

PLACE_BACK_DISTANCE_M = 1000.0
"""With placing on, a vehicle found this far from where it was last seen on the grid is placed
back there (a rebooted simulator starts at its default place). Not :func:`auvsampler.motion.
jumped`, which asks whether a vehicle went farther than it drives in the time between two
fixes: this is asked after the vehicle was not driven (its plan ended, or the actor was away),
over a time the fixes cannot give (a rebooted vehicle's clock starts anew, an actor that
resumes does not know how long it was away), so it is a distance alone."""

VEHICLE_SILENT_S = 5.0
"""Wall seconds without an EstimatedState (DUNE and vehicle-sim send two a second) after which
the vehicle counts as gone (``vehicle_silent``; ``vehicle_back`` when it is heard again)."""

YOYO_LEAD_M = 20.0
"""Turn points of a yo-yo leg are spaced so that a vehicle at its pitch limit is at each turn
depth this far before the point: there when it comes within DUNE's horizontal tolerance
(15 m), so that it goes on to the next turn without circling to finish its depth change."""

_FRS = imcpy.FollowRefState.StateEnum
_PROX = imcpy.FollowRefState.ProximityBits


class ImcVehicle:
    """The FollowReference plan of one vehicle, streamed over its :class:`VehicleLink`."""

    def __init__(self, link: VehicleLink, name: str, *, depth_m: float, speed_m_s: float,
                 max_pitch_deg: float, followref_timeout_s: float, min_timeout_wall_s: float,
                 restart_delay_s: float, place: bool, place_tolerance_m: float,
                 place_timeout_s: float, on_arrival: Callable[[], None],
                 event: Callable[..., None], finishing: Callable[[], bool],
                 last_good: Callable[[], tuple[float, float] | None] | None = None) -> None:
        self.link = link
        self.name = name
        self.depth_m = float(depth_m)
        self.speed_m_s = float(speed_m_s)
        self.max_pitch_deg = float(max_pitch_deg)
        self.followref_timeout_s = followref_timeout_s
        self.min_timeout_wall_s = min_timeout_wall_s
        self.restart_delay_s = restart_delay_s
        self.place = place
        self.place_tolerance_m = place_tolerance_m
        self.place_timeout_s = place_timeout_s
        self.on_arrival = on_arrival
        self.event = event
        self.finishing = finishing
        self.active = False
        """True while the mission drives the vehicle (from its first waypoint to the end)."""
        self.current: Waypoint | None = None
        self.references: list[tuple[float, float, float]] = []
        """The current leg's References (lat deg, lon deg, depth m): turn points, then the
        waypoint."""
        self.reference_index = 0
        self.done = False
        self.held = False
        self.advancing = False
        self.plan_restarts = 0
        self.good_position: tuple[float, float] | None = None
        """Where the vehicle was last placed."""
        self.last_good: Callable[[], tuple[float, float] | None] = (
            last_good if last_good is not None else lambda: self.good_position)
        """Where the vehicle was last seen on the grid without a jump (lat, lon deg)."""
        self._restart_at: float | None = None
        self._restarting = False
        self._session_ref_sent: Any = None
        self._rate_hint = 1.0
        self._last_heard: tuple[float, float, float] | None = None
        """(monotonic s, lat, lon) of the vehicle's last EstimatedState."""
        self._silent_from: tuple[float, float, float] | None = None
        """``_last_heard`` when the vehicle went silent; None while it is heard."""

    @property
    def system_name(self) -> str:
        return self.link.system_name

    @property
    def silent(self) -> bool:
        """The vehicle has gone silent (``vehicle_silent``) and not been heard since."""
        return self._silent_from is not None

    # -- the runner's vehicle port (any thread) ---------------------------------------------
    def go_to(self, waypoint: Waypoint, time_s: float) -> None:
        self._on_loop(self._go_to, waypoint)

    def stop(self, time_s: float) -> None:
        self._on_loop(self._stop)

    def _on_loop(self, fn: Callable[..., None], *args: Any) -> None:
        self.link.call_threadsafe(fn, *args)

    def _go_to(self, waypoint: Waypoint) -> None:
        first = self.current is None and not self.active
        self.current = waypoint
        self.references = self.leg_references(waypoint)
        self.reference_index = 0
        self.advancing = False
        if first:
            self.active = True
            self.begin_session()
        else:
            self.send_current()

    def _stop(self) -> None:
        """The runner has no next waypoint: end the plan; the actor stays until the mission
        ends, still merging its peers' cells (as a finished vehicle in ``sim``)."""
        self.done = self.held = True
        self.advancing = False
        self._restart_at = None
        self.current = None
        self.references = []
        logger.info("%s: the vehicle is done; waiting for the mission to end",
                    self.system_name)
        self.link.spawn(self.end_plan(), "end-plan")

    # -- the plan -----------------------------------------------------------------------------
    def timeout_s(self) -> float:
        rate = self.link.vehicle_clock_rate
        if rate is not None and rate >= 1.0:
            self._rate_hint = rate
        return max(self.followref_timeout_s, self._rate_hint * self.min_timeout_wall_s)

    def begin_session(self) -> None:
        self._session_ref_sent = None
        try:
            self.link.start_follow_reference(f"auvsampler-{self.name}",
                                             timeout_s=self.timeout_s())
        except RuntimeError as exc:  # the vehicle vanished meanwhile
            logger.warning("%s: cannot start the plan: %s", self.system_name, exc)
            self._restart_at = time.monotonic() + self.restart_delay_s

    def leg_references(self, wp: Waypoint) -> list[tuple[float, float, float]]:
        """The References of a leg to ``wp`` from where the vehicle is: the waypoint at its
        depth, or for a yo-yo the turn points and then the waypoint at the profile's end
        depth."""
        pos, plan = self.link.position, wp.depth_plan
        if plan.yoyo_m is None or pos is None:
            return [(wp.lat_deg, wp.lon_deg, plan.depth_m)]
        length_m = distance_m(pos.lat_deg, pos.lon_deg, wp.lat_deg, wp.lon_deg)
        profile = leg_profile(pos.depth_m, plan.depth_m, plan.yoyo_m, length_m,
                              self.max_pitch_deg, lead_m=YOYO_LEAD_M, dwell_m=plan.dwell_m)
        refs = []
        for x, d in zip(profile.distances_m[1:-1], profile.depths_m[1:-1], strict=True):
            f = x / length_m
            refs.append((pos.lat_deg + f * (wp.lat_deg - pos.lat_deg),
                         pos.lon_deg + f * (wp.lon_deg - pos.lon_deg), d))
        refs.append((wp.lat_deg, wp.lon_deg, profile.end_depth_m))
        return refs

    def send_current(self) -> None:
        wp = self.current
        if wp is None or not self.references:
            return
        lat, lon, depth = self.references[self.reference_index]
        try:
            self.link.send_reference(lat, lon, depth, wp.speed_m_s)
        except RuntimeError as exc:
            logger.debug("%s: reference not sent: %s", self.system_name, exc)

    def tick(self) -> None:
        """Restart a plan that ended, once its delay is over, and tell when the vehicle has
        gone silent (the actor's tick calls this)."""
        heard = self._last_heard
        if (self.active and heard is not None and self._silent_from is None
                and time.monotonic() - heard[0] > VEHICLE_SILENT_S):
            self._silent_from = heard
            self.event("vehicle_silent", after_s=VEHICLE_SILENT_S)
            logger.warning("%s: nothing heard from %s for %.0f s", self.system_name, self.name,
                           VEHICLE_SILENT_S)
        if (self._restart_at is not None and time.monotonic() >= self._restart_at
                and not self.finishing() and not self.held and not self._restarting):
            self._restart_at = None
            self.link.spawn(self._restart_plan(), "restart-plan")

    def on_position(self, position: Any) -> None:
        """An EstimatedState: a vehicle that was silent is back (said with how long it was
        away and how far it moved meanwhile: a rebooted simulator starts elsewhere)."""
        now = time.monotonic()
        gone = self._silent_from
        if gone is not None:
            self._silent_from = None
            away_s = now - gone[0]
            moved_m = distance_m(gone[1], gone[2], position.lat_deg, position.lon_deg)
            self.event("vehicle_back", away_s=round(away_s, 1), moved_m=round(moved_m, 1))
            logger.warning("%s: %s is back after %.0f s, %.0f m from where it was",
                           self.system_name, self.name, away_s, moved_m)
            self.link.greet_vehicle()
        self._last_heard = (now, position.lat_deg, position.lon_deg)

    def on_plan_active(self, session: FollowRefSession) -> None:
        """The vehicle runs our plan (its FollowRefState names us)."""
        if self.active and session is self.link.session:
            self.event("plan_active", attempts=session.start_attempts)

    def on_plan_ended(self, session: FollowRefSession) -> None:
        if (not self.active or self.finishing() or session is not self.link.session
                or self.done):  # ended by us: the vehicle is done
            return
        self.event("plan_ended", outcome=session.outcome, info=session.info)
        logger.warning("%s: plan ended (%s%s)", self.system_name, session.outcome,
                       f": {session.info}" if session.info else "")
        if not self.held:
            self._restart_at = time.monotonic() + self.restart_delay_s

    def on_plan_control(self, msg: imcpy.PlanControl) -> None:
        # an operator (e.g. Neptus) stopping the vehicle: do not fight it
        pc = imcpy.PlanControl
        if (self.active and not self.finishing() and not self.held
                and msg.op == pc.OperationEnum.STOP and msg.type == pc.TypeEnum.SUCCESS
                and msg.dst not in (self.link.imc_id, BROADCAST_ID)):
            self.held = True
            self._restart_at = None
            self.event("held", by=int(msg.dst))
            logger.warning("%s: system 0x%04X stopped the plan; holding (end the actor to "
                           "finish)", self.system_name, msg.dst)

    def on_follow_ref_state(self, msg: imcpy.FollowRefState) -> None:
        s = self.link.session
        if (not self.active or self.finishing() or s is None
                or s.phase is not SessionPhase.FOLLOWING or msg.control_src != self.link.imc_id):
            return
        if self._session_ref_sent is not s:
            self._session_ref_sent = s
            self.send_current()
            return
        wp, ref = self.current, msg.reference
        if (self.advancing or wp is None or not self.references or ref is None
                or not wants_next_reference(msg)):
            return
        lat, lon, _ = self.references[self.reference_index]
        if not (math.isclose(ref.lat, math.radians(lat), abs_tol=1e-9)
                and math.isclose(ref.lon, math.radians(lon), abs_tol=1e-9)):
            return
        if self.reference_index < len(self.references) - 1:  # a turn point of a yo-yo
            if msg.state == _FRS.GOTO and not msg.proximity & _PROX.Z_NEAR:
                return
            self.reference_index += 1
            self.send_current()
            return
        self.advancing = True
        self.on_arrival()

    async def _restart_plan(self) -> None:
        if self._restarting:
            return
        self._restarting = True
        try:
            self._restart_at = None
            while not self.link.connected:
                if self.finishing():
                    return
                await asyncio.sleep(0.05)
            count = self.link.estimated_states_received
            with contextlib.suppress(TimeoutError):
                await self.link.wait_until(
                    lambda: self.link.estimated_states_received > count, 10.0,
                    what="a fresh EstimatedState")
            if self.place:
                await self.place_back_if_moved()
            if self.finishing() or self.held:
                return
            self.plan_restarts += 1
            self.event("plan_restart", count=self.plan_restarts)
            logger.warning("%s: restarting the FollowReference plan (%d)", self.system_name,
                           self.plan_restarts)
            self.begin_session()
        finally:
            self._restarting = False

    def no_plan_running(self) -> bool:
        """Our plan has ended and the vehicle's last PlanControlState shows no plan running."""
        s, pcs = self.link.session, self.link.plan_control_state
        idle = (imcpy.PlanControlState.StateEnum.READY, imcpy.PlanControlState.StateEnum.BLOCKED)
        return (pcs is not None and pcs.state in idle
                and (s is None or s.phase is SessionPhase.ENDED))

    async def end_plan(self) -> None:
        """A final Reference with MANDONE, then PlanControl STOP (each answered or not)."""
        s, pos = self.link.session, self.link.position
        if self.link.vehicle is None:
            return
        if s is not None and s.phase is SessionPhase.FOLLOWING and pos is not None:
            try:
                self.link.send_reference(pos.lat_deg, pos.lon_deg, self.depth_m,
                                         self.speed_m_s, final=True)
                await self.link.wait_until(lambda: s.phase is SessionPhase.ENDED, 5.0,
                                           what="plan end after MANDONE")
            except (RuntimeError, TimeoutError) as exc:
                logger.warning("%s: %s", self.system_name, exc)
        if self.no_plan_running():
            return  # MANDONE ended it (or it ended before): a STOP would only be refused
        try:
            req = self.link.stop_plan()
            await self.link.wait_for(imcpy.PlanControl, lambda m: m.request_id == req, 3.0)
        except (RuntimeError, TimeoutError) as exc:
            logger.warning("%s: plan stop: %s", self.system_name, exc)

    # -- placing a simulated vehicle --------------------------------------------------------
    async def place_at(self, lat_deg: float, lon_deg: float) -> bool:
        """GpsFix MANUAL_INPUT until the vehicle reports a position there."""
        deadline = time.monotonic() + self.place_timeout_s
        while time.monotonic() < deadline and not self.finishing():
            if self.link.vehicle is not None:
                self.link.place_vehicle(lat_deg, lon_deg)
            t_sent = time.monotonic()
            while time.monotonic() - t_sent < 5.0:
                pos = self.link.position
                if pos is not None and distance_m(pos.lat_deg, pos.lon_deg, lat_deg,
                                                  lon_deg) < self.place_tolerance_m:
                    self.good_position = (lat_deg, lon_deg)
                    self.event("placed", lat_deg=lat_deg, lon_deg=lon_deg)
                    return True
                await asyncio.sleep(0.05)
        if not self.finishing():
            logger.warning("%s: vehicle did not move to %.6f, %.6f within %.0f s",
                           self.system_name, lat_deg, lon_deg, self.place_timeout_s)
        return False

    async def place_back_if_moved(self) -> None:
        pos, good = self.link.position, self.last_good()
        if pos is None or good is None:
            return
        if distance_m(pos.lat_deg, pos.lon_deg, *good) > PLACE_BACK_DISTANCE_M:
            logger.warning("%s: vehicle is %.0f m from where it was; placing it back",
                           self.system_name, distance_m(pos.lat_deg, pos.lon_deg, *good))
            await self.place_at(*good)
