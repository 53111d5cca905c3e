"""`VehicleLink`: a loopback IMC actor bound to one vehicle, found by its system name.

It keeps the vehicle's position (EstimatedState through `imcpy.coordinates.toWGS84`),
FollowRefState, VehicleState, PlanControl, PlanControlState and EntityList, and sends the
commands a FollowReference mission needs: GpsFix placement, plan start with retries,
References re-sent so the maneuver never times out, MANDONE, plan stop. The plan's own
bookkeeping is a `FollowRefSession` (`auvsampler.imc.followref_session`).

Every method runs on the actor's event-loop thread.
"""

from __future__ import annotations

import logging
import math
import time

import imcpy
from imcpy.decorators import Subscribe
from imcpy.node import IMCNode

from auvsampler.imc.followref_session import FollowRefSession, SessionPhase
from auvsampler.imc.link_config import ENTITY_DAEMON, ENTITY_MAIN, LinkConfig
from auvsampler.imc.messages import (
    ANY_ENTITY,
    BROADCAST_ID,
    build_gps_fix,
    build_plan_stop,
    build_reference,
    parse_entity_list,
    position_from_estimated_state,
)
from auvsampler.imc.node import LoopbackActor
from auvsampler.motion import Position

logger = logging.getLogger("auvsampler.imc")

_PC = imcpy.PlanControl


class VehicleLink(LoopbackActor):
    """A LoopbackActor bound to one vehicle, found by its IMC system name.

    Override the ``on_*`` hooks (keep them short; push heavy work to `run_blocking`).
    """

    def __init__(self, config: LinkConfig, vehicle_name: str, *,
                 reference_resend_s: float = 1.0, start_retry_s: float = 3.0):
        super().__init__(config)
        if not vehicle_name:
            raise ValueError("vehicle_name must be a non-empty string")
        if reference_resend_s <= 0 or start_retry_s <= 0:
            raise ValueError("reference_resend_s and start_retry_s must be > 0")
        self.vehicle_name = vehicle_name
        self.reference_resend_s = reference_resend_s
        self.start_retry_s = start_retry_s
        self.vehicle_id: int | None = None
        self.vehicle_entities: dict[str, int] = {}
        self.position: Position | None = None
        self.estimated_state: imcpy.EstimatedState | None = None
        self.follow_ref_state: imcpy.FollowRefState | None = None
        self.vehicle_state: imcpy.VehicleState | None = None
        self.plan_control_state: imcpy.PlanControlState | None = None
        self.session: FollowRefSession | None = None
        self.estimated_states_received = 0
        self._request_counter = int(time.time()) & 0xFFF
        self._clock_first: tuple[float, float] | None = None
        self._clock_last: tuple[float, float] | None = None
        self._t_entity_query = -math.inf
        self.add_periodic(self._session_tick, 0.02, "followref")

    # ----------------------------------------------------------------- vehicle discovery
    @property
    def vehicle(self) -> IMCNode | None:
        """The vehicle's node, or None until it has announced itself."""
        if self.vehicle_id is None:
            return None
        try:
            return self.resolve_node_id((self.vehicle_id, self.vehicle_name))
        except KeyError:
            return None

    @property
    def connected(self) -> bool:
        """True once the vehicle has announced itself and sent an EstimatedState."""
        return self.vehicle is not None and self.position is not None

    def on_connect(self, node_id: tuple[int, str]) -> None:
        src, name = node_id
        if name != self.vehicle_name:
            return
        if self.vehicle_id is not None and self.vehicle_id != src:
            logger.warning("%s: vehicle %r now announces id 0x%04X (was 0x%04X)",
                           self.system_name, name, src, self.vehicle_id)
        self.vehicle_id = src
        self.greet_vehicle()
        self.on_vehicle_found(src)

    def greet_vehicle(self) -> None:
        """Our Announce straight to the vehicle and a query of its entities: what a vehicle
        just found, or back from a reboot, needs before it takes our commands."""
        node = self.vehicle
        if node is not None:
            self.announce_to_node(node)
            self._query_entities(node)

    def on_disconnect(self, node_id: tuple[int, str]) -> None:
        if node_id == (self.vehicle_id, self.vehicle_name):
            logger.warning("%s: lost vehicle %s", self.system_name, self.vehicle_name)
            self.vehicle_id = None
            if self.session is not None and self.session.phase is not SessionPhase.ENDED:
                self._end_session("lost", "vehicle stopped announcing itself")
            self.on_vehicle_lost()

    def _query_entities(self, node: IMCNode) -> None:
        q = imcpy.EntityList()
        q.op = imcpy.EntityList.OperationEnum.QUERY
        q.src_ent = ENTITY_DAEMON
        self.send_to_system(node, q)
        self._t_entity_query = time.monotonic()

    def _from_vehicle(self, msg: imcpy.Message) -> bool:
        if self.vehicle_id is None:
            node = self.find_node(self.vehicle_name)
            if node is None:
                return False
            self.vehicle_id = node.src
        return msg.src == self.vehicle_id

    async def wait_for_vehicle(self, timeout_s: float = 30.0) -> Position:
        """Await the vehicle's announcement and first EstimatedState; returns its position."""
        await self.wait_until(lambda: self.connected, timeout_s,
                              what=f"vehicle {self.vehicle_name!r} announced with a position")
        assert self.position is not None
        return self.position

    def vehicle_entity(self, label: str) -> int | None:
        """Entity id of one of the vehicle's entities, from its EntityList."""
        return self.vehicle_entities.get(label)

    @property
    def reference_resend_wall_s(self) -> float:
        """Wall-clock period of Reference re-sends: `reference_resend_s` of vehicle time, so a
        vehicle-sim running K times faster gets them K times as often (never above 50 Hz)."""
        rate = self.vehicle_clock_rate or 1.0
        return max(self.reference_resend_s / max(rate, 1.0), 0.02)

    @property
    def vehicle_clock_rate(self) -> float | None:
        """Vehicle clock seconds per wall second, from EstimatedState stamps (1 for DUNE;
        K for a vehicle-sim run with --speed-factor K). None until 1 s of data."""
        if self._clock_first is None or self._clock_last is None:
            return None
        dwall = self._clock_last[1] - self._clock_first[1]
        if dwall < 1.0:
            return None
        return (self._clock_last[0] - self._clock_first[0]) / dwall

    # ----------------------------------------------------------------- subscriptions
    @Subscribe(imcpy.EstimatedState)
    def _recv_estimated_state(self, msg: imcpy.EstimatedState) -> None:
        if not self._from_vehicle(msg):
            return
        self.estimated_state = msg
        self.position = position_from_estimated_state(msg)
        self.estimated_states_received += 1
        sample = (float(msg.timestamp), time.monotonic())
        if self._clock_last is not None and sample[0] < self._clock_last[0] - 1.0:
            self._clock_first = self._clock_last = None  # the vehicle's clock restarted
        if self._clock_first is None or sample[1] - self._clock_first[1] > 60.0:
            self._clock_first = self._clock_last or sample
        self._clock_last = sample
        self.on_position(self.position)

    @Subscribe(imcpy.FollowRefState)
    def _recv_follow_ref_state(self, msg: imcpy.FollowRefState) -> None:
        if not self._from_vehicle(msg):
            return
        self.follow_ref_state = msg
        s = self.session
        ours = msg.control_src in (self.imc_id, BROADCAST_ID) and \
            msg.control_ent in (ENTITY_MAIN, ANY_ENTITY)
        if s is not None and ours and s.on_follow_ref_state(msg):
            logger.info("%s: FollowReference %r active on %s", self.system_name, s.plan_id,
                        self.vehicle_name)
            self.on_plan_active(s)
        self.on_follow_ref_state(msg)

    @Subscribe(imcpy.VehicleState)
    def _recv_vehicle_state(self, msg: imcpy.VehicleState) -> None:
        if not self._from_vehicle(msg):
            return
        self.vehicle_state = msg
        self.on_vehicle_state(msg)

    @Subscribe(imcpy.PlanControl)
    def _recv_plan_control(self, msg: imcpy.PlanControl) -> None:
        if not self._from_vehicle(msg) or msg.type == _PC.TypeEnum.REQUEST:
            return
        s = self.session
        if s is not None and msg.dst in (self.imc_id, BROADCAST_ID) and s.on_reply(msg):
            self._end_session("rejected", msg.info)
        self.on_plan_control(msg)

    @Subscribe(imcpy.PlanControlState)
    def _recv_plan_control_state(self, msg: imcpy.PlanControlState) -> None:
        if not self._from_vehicle(msg):
            return
        self.plan_control_state = msg
        s = self.session
        if s is not None and (outcome := s.outcome_of(msg)) is not None:
            info = s.info
            if not info and self.vehicle_state is not None:
                info = self.vehicle_state.last_error
            self._end_session(outcome, info)
        self.on_plan_control_state(msg)

    @Subscribe(imcpy.EntityList)
    def _recv_vehicle_entities(self, msg: imcpy.EntityList) -> None:
        if msg.op != imcpy.EntityList.OperationEnum.REPORT or not self._from_vehicle(msg):
            return
        self.vehicle_entities = parse_entity_list(msg.list)
        self.on_entity_list(self.vehicle_entities)

    # ----------------------------------------------------------------- hooks
    def on_vehicle_found(self, imc_id: int) -> None:
        """Hook: the vehicle announced itself (first time or with a new id)."""

    def on_vehicle_lost(self) -> None:
        """Hook: the vehicle has not been heard for a minute."""

    def on_position(self, position: Position) -> None:
        """Hook: a new EstimatedState from the vehicle."""

    def on_follow_ref_state(self, msg: imcpy.FollowRefState) -> None:
        """Hook: a FollowRefState from the vehicle (any control source)."""

    def on_vehicle_state(self, msg: imcpy.VehicleState) -> None:
        """Hook: a VehicleState from the vehicle."""

    def on_plan_control(self, msg: imcpy.PlanControl) -> None:
        """Hook: a PlanControl reply (SUCCESS/FAILURE/IN_PROGRESS) from the vehicle."""

    def on_plan_control_state(self, msg: imcpy.PlanControlState) -> None:
        """Hook: a PlanControlState from the vehicle."""

    def on_entity_list(self, entities: dict[str, int]) -> None:
        """Hook: the vehicle's entity list arrived."""

    def on_plan_active(self, session: FollowRefSession) -> None:
        """Hook: the vehicle's FollowRefState names us: the plan takes References."""

    def on_plan_ended(self, session: FollowRefSession) -> None:
        """Hook: the FollowReference plan ended (session.outcome, session.info)."""

    # ----------------------------------------------------------------- commands
    def _require_vehicle(self) -> IMCNode:
        node = self.vehicle or self.find_node(self.vehicle_name)
        if node is None:
            raise RuntimeError(f"vehicle {self.vehicle_name!r} has not announced itself yet")
        self.vehicle_id = node.src
        return node

    def next_request_id(self) -> int:
        self._request_counter = (self._request_counter + 1) & 0xFFFF
        return self._request_counter

    def place_vehicle(self, lat_deg: float, lon_deg: float, height_m: float = 0.0) -> None:
        """Send a MANUAL_INPUT GpsFix: a simulated vehicle (DUNE or vehicle-sim) jumps there."""
        node = self._require_vehicle()
        fix = build_gps_fix(lat_deg, lon_deg, height_m)
        self.send(node, fix)

    def start_follow_reference(self, plan_id: str = "auvsampler-followref",
                               timeout_s: float = 30.0, loiter_radius_m: float = 0.0,
                               altitude_interval_m: float = 0.0) -> FollowRefSession:
        """Start a FollowReference plan controlled by this actor (control_src = our id,
        control_ent = our entity). START is re-sent every `start_retry_s` until the vehicle's
        FollowRefState names us; afterwards the last Reference is re-sent every
        `reference_resend_s` of vehicle time so the maneuver's `timeout_s` (vehicle seconds)
        never fires while we run."""
        node = self._require_vehicle()
        session = FollowRefSession(plan_id=plan_id, timeout_s=timeout_s,
                                   loiter_radius_m=loiter_radius_m,
                                   altitude_interval_m=altitude_interval_m,
                                   request_id=self.next_request_id())
        pc = session.start_request(self.imc_id, ENTITY_MAIN)  # validates before replacing
        self.session = session
        self._send_start(node, pc)
        return session

    def _send_start(self, node: IMCNode, pc: imcpy.PlanControl | None = None) -> None:
        s = self.session
        assert s is not None
        if pc is None:
            s.request_id = self.next_request_id()
            pc = s.start_request(self.imc_id, ENTITY_MAIN)
        s.start_attempts += 1
        s.t_start_sent = time.monotonic()
        self.send(node, pc)

    def send_reference(self, lat_deg: float, lon_deg: float, depth_m: float, speed_m_s: float,
                       final: bool = False, radius_m: float | None = None) -> imcpy.Reference:
        """Send a Reference (and keep re-sending it). `final=True` sets MANDONE: the plan ends.

        Raises RuntimeError unless a FollowReference session is active.
        """
        s = self.session
        if s is None or s.phase in (SessionPhase.ENDED, SessionPhase.IDLE):
            raise RuntimeError("no FollowReference plan is active; call start_follow_reference")
        ref = build_reference(lat_deg, lon_deg, depth_m, speed_m_s, final=final,
                              radius_m=radius_m)
        s.last_reference = ref
        if final:
            s.phase = SessionPhase.FINISHING
        self._transmit_reference()
        return ref

    def _transmit_reference(self) -> None:
        s = self.session
        if s is None or s.last_reference is None:
            return
        node = self.vehicle
        if node is None:
            return
        ref = s.last_reference.clone()
        ref.src_ent = ENTITY_MAIN
        self.send(node, ref, dst_ent=ANY_ENTITY)
        s.t_reference_sent = time.monotonic()
        s.references_sent += 1

    def stop_plan(self) -> int:
        """PlanControl STOP; returns its request id. The session ends as 'stopped'."""
        node = self._require_vehicle()
        req = self.next_request_id()
        plan_id = self.session.plan_id if self.session is not None else ""
        if self.session is not None:
            self.session.request_stop()
        self.send(node, build_plan_stop(plan_id, req))
        return req

    def _end_session(self, outcome: str, info: str) -> None:
        s = self.session
        if s is None or not s.end(outcome, info):
            return
        logger.info("%s: plan %r ended: %s (%s)", self.system_name, s.plan_id, outcome, info)
        self.on_plan_ended(s)

    def _session_tick(self) -> None:
        node = self.vehicle
        if node is None:
            return
        now = time.monotonic()
        if not self.vehicle_entities and now - self._t_entity_query > 10.0:
            self._query_entities(node)
        s = self.session
        if s is None:
            return
        if s.start_due(now, self.start_retry_s):
            logger.info("%s: no FollowRefState yet, re-sending START (%d)", self.system_name,
                        s.start_attempts)
            self._send_start(node)
        elif s.reference_due(now, self.reference_resend_wall_s):
            self._transmit_reference()
