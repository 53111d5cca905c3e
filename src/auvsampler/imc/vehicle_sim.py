"""A small IMC vehicle that behaves on the wire like DUNE's simulated LAUV (lauv-simulator-1).

It announces itself (type UUV), sends Heartbeats, EntityList, EstimatedState (reference
lat/lon plus x/y/z offsets, 2 Hz of simulated time), VehicleState (SERVICE / MANEUVER),
PlanControlState (READY / INITIALIZING / EXECUTING, last outcome) and answers PlanControl
requests with SUCCESS/FAILURE replies echoing request_id, as DUNE's Plan.Engine and
Vehicle Supervisor do. It runs FollowReference plans (see `imc_followref`), and a GpsFix of
type MANUAL_INPUT moves it, like DUNE's simulator.

Its clock runs `speed_factor` times faster than the wall clock: positions advance K times
faster, the FollowReference timeout counts simulated seconds, and every message it sends is
stamped with simulated time. Like DUNE it only talks to systems that announced themselves
(`require_announce`), and only to those heard from in the last 30 s.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import imcpy
from imcpy.decorators import Subscribe
from imcpy.node import IMCNode

from auvsampler.imc.followref import (
    MANDONE_INFO,
    PATH_ERROR,
    FollowReferenceManeuver,
    FollowRefParams,
    ManeuverEvent,
)
from auvsampler.imc.kinematics import Kinematics, MotionCommand, SimClock, VehicleLimits
from auvsampler.imc.link_config import DUNE_DISCOVERY_PORTS, ENTITY_DAEMON, LinkConfig
from auvsampler.imc.messages import (
    BROADCAST_ID,
    check_lat_lon,
    format_entity_list,
    vehicle_imc_id,
)
from auvsampler.imc.node import LoopbackActor

logger = logging.getLogger("auvsampler.vehicle_sim")

_PC = imcpy.PlanControl
_PCS = imcpy.PlanControlState
_VS = imcpy.VehicleState
NO_MANEUVER = 0xFFFF

DUNE_DEFAULT_POSITION_DEG = (41.1850, -8.7062)
"""Where DUNE's lauv-simulator-1 starts ('Initial Position' of its GPS simulator)."""

ENTITIES = {
    "Daemon": 0, "Path Control": 13, "Follow Reference Maneuver": 17, "Navigation": 49,
    "Plan Database": 50, "Plan Engine": 51, "CTD": 53, "Depth Sensor": 55, "GPS": 59,
    "Simulation Engine": 70, "Vehicle Supervisor": 71, "Service Announcer": 72,
    "Service Discovery": 75, "Logger": 78, "UDP": 80,
}
"""Entities in EntityList: the labels and ids DUNE 2026.01's lauv-simulator-1 gives them."""


@dataclass
class VehicleSimConfig:
    """Settings of a simulated vehicle. Defaults follow DUNE's lauv-simulator-1."""

    name: str = "lauv-simulator-1"
    imc_id: int | None = None
    """None: DUNE's id for known names (lauv-simulator-1 = 0x00D1), else derived from name."""
    lat_deg: float = DUNE_DEFAULT_POSITION_DEG[0]
    lon_deg: float = DUNE_DEFAULT_POSITION_DEG[1]
    speed_factor: float = 1.0
    host: str = "127.0.0.1"
    imc_port: int | None = None
    """None: first free of 6002-6030 (DUNE's 'Local Port' and its fallback)."""
    discovery_port: int | None = None
    """None: first free of 30100-30104; 0: ephemeral (tests)."""
    listen_discovery: bool = True
    announce_ports: tuple[int, ...] = DUNE_DISCOVERY_PORTS
    announce_to: tuple[tuple[str, int], ...] = ()
    announce_period_s: float = 10.0
    require_announce: bool = True
    contact_timeout_s: float = 30.0
    tick_hz: float = 20.0
    estimated_state_period_s: float = 0.5
    vehicle_state_period_s: float = 0.5
    plan_state_period_s: float = 1.0 / 3.0
    followref: FollowRefParams = field(default_factory=FollowRefParams)
    limits: VehicleLimits = field(default_factory=VehicleLimits)
    lsf_path: str | None = None

    def __post_init__(self) -> None:
        check_lat_lon(self.lat_deg, self.lon_deg)
        if not (math.isfinite(self.speed_factor) and self.speed_factor > 0):
            raise ValueError(f"speed factor must be > 0, got {self.speed_factor!r}")
        if self.tick_hz <= 0:
            raise ValueError("tick_hz must be > 0")
        if self.imc_id is None:
            self.imc_id = vehicle_imc_id(self.name)

    def link_config(self) -> LinkConfig:
        return LinkConfig(system_name=self.name, imc_id=self.imc_id, system_type="UUV",
                          entity_label="Vehicle Supervisor", host=self.host,
                          imc_port=self.imc_port, imc_port_range=(6002, 6030),
                          discovery_port=self.discovery_port,
                          listen_discovery=self.listen_discovery,
                          announce_ports=self.announce_ports, announce_to=self.announce_to,
                          announce_period_s=self.announce_period_s, lsf_path=self.lsf_path)


@dataclass
class _Request:
    src: int
    src_ent: int
    request_id: int
    op: int
    plan_id: str


class VehicleSim(LoopbackActor):
    """The built-in IMC vehicle. `await start()` in a running loop, or `run()`."""

    def __init__(self, config: VehicleSimConfig | None = None):
        self.sim_config = config or VehicleSimConfig()
        super().__init__(self.sim_config.link_config())
        self.entities = dict(ENTITIES)
        self.sim_clock = SimClock(self.sim_config.speed_factor)
        self.kinematics = Kinematics(self.sim_config.lat_deg, self.sim_config.lon_deg,
                                     self.sim_config.limits)
        self.maneuver: FollowReferenceManeuver | None = None
        self.plan_spec: imcpy.PlanSpecification | None = None
        self.plan_state = _PCS.StateEnum.READY
        self.plan_id = ""
        self.man_id = ""
        self.last_outcome = _PCS.LastPlanOutcomeEnum.NONE
        self.op_mode = _VS.OperationModeEnum.SERVICE
        self.maneuver_stime = -1.0
        self.maneuver_done = False
        self.last_error = ""
        self.last_error_time = -1.0
        self._request: _Request | None = None
        self._statistics: imcpy.PlanStatistics | None = None
        self._heard: dict[int, float] = {}
        self._t_sim_last = self.sim_clock.now()
        self._t_next_es = self._t_next_vs = self._t_next_pcs = self._t_sim_last
        self.references_received = 0
        self.add_periodic(self._tick, 1.0 / self.sim_config.tick_hz, "tick")

    # ----------------------------------------------------------------- clock, sockets
    def clock(self) -> float:
        return self.sim_clock.now()

    def entity(self, label: str) -> int:
        return self.entities[label]

    # ----------------------------------------------------------------- contacts
    def accept_message(self, msg: imcpy.Message, addr: tuple[str, int]) -> bool:
        if isinstance(msg, imcpy.Announce):
            self._heard[msg.src] = time.monotonic()
            return True
        known = any(src == msg.src for src, _ in self._nodes)
        if self.sim_config.require_announce and not known:
            return False
        self._heard[msg.src] = time.monotonic()
        return True

    def contacts(self) -> list[IMCNode]:
        """Nodes that announced themselves and were heard from within contact_timeout_s."""
        now = time.monotonic()
        timeout = self.sim_config.contact_timeout_s
        return [n for n in self._nodes.values()
                if now - self._heard.get(n.src, -math.inf) <= timeout]

    def on_connect(self, node_id: tuple[int, str]) -> None:
        node = self._nodes.get(node_id)
        if node is None:
            return
        logger.info("%s: new contact %s (0x%04X)", self.system_name, node.sys_name, node.src)
        self.announce_to_node(node)
        report = imcpy.EntityList()
        report.op = imcpy.EntityList.OperationEnum.REPORT
        report.list = format_entity_list(self.entities)
        report.src_ent = ENTITY_DAEMON
        self.send_to_system(node, report)

    def _emit(self, msg: imcpy.Message, entity: str, dst: int = BROADCAST_ID,
              dst_ent: int = 0xFF) -> None:
        """Send to every contact (DUNE's UDP transport sends to all active nodes)."""
        addrs: list[tuple[str, int]] = []
        for node in self.contacts():
            addrs.extend(self.node_addresses(node))
        msg.src_ent = self.entities[entity]
        self._stamp(msg, dst, dst_ent, True)
        if addrs:
            self._sendto(imcpy.Packet.serialize(msg), dict.fromkeys(addrs))

    def update_announce(self, announce: imcpy.Announce) -> None:
        lat, lon = self.kinematics.absolute_lat_lon_rad()
        announce.lat, announce.lon = lat, lon
        announce.height = self.kinematics.origin_height_m

    # ----------------------------------------------------------------- periodic state
    def _advance(self) -> float:
        """Move the vehicle up to the current simulated time; returns that time."""
        now = self.sim_clock.now()
        self.kinematics.step(now - self._t_sim_last)
        self._t_sim_last = now
        return now

    def _tick(self) -> None:
        now = self._advance()
        if self.maneuver is not None:
            self._handle_event(self.maneuver.tick(now, self.kinematics))
        if now >= self._t_next_es:
            self._t_next_es = max(self._t_next_es + self.sim_config.estimated_state_period_s, now)
            self._emit(self.estimated_state(), "Navigation")
        if now >= self._t_next_vs:
            self._t_next_vs = max(self._t_next_vs + self.sim_config.vehicle_state_period_s, now)
            self._send_vehicle_state()
        if now >= self._t_next_pcs:
            self._t_next_pcs = max(self._t_next_pcs + self.sim_config.plan_state_period_s, now)
            self._send_plan_state()

    def estimated_state(self) -> imcpy.EstimatedState:
        k = self.kinematics
        es = imcpy.EstimatedState()
        es.lat, es.lon, es.height = k.origin_lat_rad, k.origin_lon_rad, k.origin_height_m
        es.x, es.y, es.z = k.north_m, k.east_m, k.depth_m
        es.depth = k.depth_m
        es.alt = -1.0
        es.psi = k.heading_rad
        es.u = k.speed_m_s
        es.vx, es.vy, es.vz = k.vn_m_s, k.ve_m_s, k.vd_m_s
        return es

    def _send_vehicle_state(self, error_entities: str = "") -> None:
        vs = imcpy.VehicleState()
        vs.op_mode = self.op_mode
        vs.error_count = 1 if error_entities else 0
        vs.error_ents = error_entities
        maneuvering = self.op_mode == _VS.OperationModeEnum.MANEUVER
        vs.maneuver_type = imcpy.FollowReference().msg_id if maneuvering else NO_MANEUVER
        vs.maneuver_stime = self.maneuver_stime if maneuvering else -1.0
        vs.maneuver_eta = 0 if (maneuvering and self.maneuver_done) else 0xFFFF
        vs.control_loops = 0
        vs.flags = _VS.FlagsBits.MANEUVER_DONE if (maneuvering and self.maneuver_done) else 0
        vs.last_error = self.last_error
        vs.last_error_time = self.last_error_time
        self._emit(vs, "Vehicle Supervisor")

    def _send_plan_state(self) -> None:
        pcs = imcpy.PlanControlState()
        pcs.state = self.plan_state
        pcs.plan_id = self.plan_id
        pcs.plan_eta = 0
        pcs.plan_progress = -1.0
        executing = self.plan_state == _PCS.StateEnum.EXECUTING
        pcs.man_id = self.man_id if executing else ""
        pcs.man_type = imcpy.FollowReference().msg_id if executing else NO_MANEUVER
        pcs.man_eta = 0xFFFF if executing else 0
        pcs.last_outcome = self.last_outcome
        self._emit(pcs, "Plan Engine")

    # ----------------------------------------------------------------- GpsFix
    @Subscribe(imcpy.GpsFix)
    def _recv_gps_fix(self, msg: imcpy.GpsFix) -> None:
        if msg.type != imcpy.GpsFix.TypeEnum.MANUAL_INPUT:
            return
        if msg.dst not in (self.imc_id, 0xFFFF):
            return  # a placement meant for another vehicle (DUNE relays what it receives)
        if not (math.isfinite(msg.lat) and math.isfinite(msg.lon)
                and abs(msg.lat) <= math.pi / 2 and abs(msg.lon) <= math.pi):
            logger.warning("%s: ignored GpsFix with invalid position %r, %r", self.system_name,
                           msg.lat, msg.lon)
            return
        self._advance()
        self.kinematics.reset_origin(msg.lat, msg.lon, msg.height)
        logger.info("%s: placed at %.6f, %.6f by 0x%04X", self.system_name,
                    math.degrees(msg.lat), math.degrees(msg.lon), msg.src)

    # ----------------------------------------------------------------- References
    @Subscribe(imcpy.Reference)
    def _recv_reference(self, msg: imcpy.Reference) -> None:
        if msg.dst not in (self.imc_id, BROADCAST_ID) or self.maneuver is None:
            return
        self.references_received += 1
        now = self._advance()
        event = self.maneuver.on_reference(msg, msg.src, msg.src_ent, now, self.kinematics)
        self._handle_event(event)

    def _handle_event(self, event: ManeuverEvent) -> None:
        if event.follow_ref_state is not None:
            self._emit(event.follow_ref_state, "Follow Reference Maneuver")
        if event.done:
            self._plan_completed()
        elif event.error == PATH_ERROR:
            self._entity_error("Path Control", PATH_ERROR)
        elif event.error:
            self._maneuver_error(event.error)

    # ----------------------------------------------------------------- plan engine
    @Subscribe(imcpy.PlanControl)
    def _recv_plan_control(self, msg: imcpy.PlanControl) -> None:
        if msg.type != _PC.TypeEnum.REQUEST or msg.dst not in (self.imc_id, BROADCAST_ID):
            return
        req = _Request(msg.src, msg.src_ent, msg.request_id, msg.op, msg.plan_id)
        if msg.op == _PC.OperationEnum.START:
            self._start_plan(req, msg.arg)
        elif msg.op == _PC.OperationEnum.STOP:
            self._stop_plan(req)
        elif msg.op == _PC.OperationEnum.GET:
            if self.plan_state == _PCS.StateEnum.EXECUTING and self.plan_spec is not None:
                self._reply(req, _PC.TypeEnum.SUCCESS, "OK", arg=self.plan_spec)
            else:
                self._reply(req, _PC.TypeEnum.FAILURE, "no plan is running")
        else:
            self._reply(req, _PC.TypeEnum.FAILURE, "plan control operation not supported")

    def _reply(self, req: _Request, kind: int, info: str) -> None:
        pc = imcpy.PlanControl()
        pc.type = kind
        pc.op = req.op
        pc.request_id = req.request_id
        pc.plan_id = req.plan_id
        pc.info = info
        if self._statistics is not None:
            pc.arg = self._statistics  # DUNE keeps the last PlanStatistics in every reply
        self._emit(pc, "Plan Engine", dst=req.src, dst_ent=req.src_ent)
        failed = kind == _PC.TypeEnum.FAILURE
        (logger.warning if failed else logger.info)(
            "%s: reply %s (%s) -- %s", self.system_name, "FAILURE" if failed else "SUCCESS",
            pc.plan_id, info)

    def _parse_plan(self, req: _Request, arg: imcpy.Message | None
                    ) -> tuple[imcpy.PlanSpecification, str, imcpy.FollowReference] | str:
        """The plan, its start maneuver id and FollowReference; or an error text."""
        if arg is None:
            return "undefined plan"  # DUNE looks the id up in its plan database
        if isinstance(arg, imcpy.FollowReference):
            spec = imcpy.PlanSpecification()
            spec.plan_id = req.plan_id
            man = imcpy.PlanManeuver()
            man.maneuver_id = "FollowReference"
            man.data = arg
            spec.maneuvers.append(man)
            spec.start_man_id = man.maneuver_id
            return spec, man.maneuver_id, arg
        if not isinstance(arg, imcpy.PlanSpecification):
            return (f"{arg.msg_name} maneuvers are not supported by vehicle-sim "
                    "(FollowReference only)")
        start = [m for m in arg.maneuvers if m.maneuver_id == arg.start_man_id]
        if not start:
            return f"plan parse failed: start maneuver {arg.start_man_id!r} not found"
        data = start[0].data
        if not isinstance(data, imcpy.FollowReference):
            name = data.msg_name if data is not None else "empty"
            return (f"plan parse failed: {name} maneuvers are not supported by vehicle-sim "
                    "(FollowReference only)")
        return arg, start[0].maneuver_id, data

    def _start_plan(self, req: _Request, arg: imcpy.Message | None) -> None:
        # as DUNE: INITIALIZING (still naming the previous plan), "plan loaded",
        # VehicleState MANEUVER, FollowRefState WAIT, EXECUTING, "...: executing maneuver"
        if self.plan_state == _PCS.StateEnum.EXECUTING:
            self.last_outcome = _PCS.LastPlanOutcomeEnum.FAILURE  # superseded
        self.maneuver = None
        self.kinematics.command = MotionCommand(mode="idle")
        self.plan_state = _PCS.StateEnum.INITIALIZING
        self._send_plan_state()
        parsed = self._parse_plan(req, arg)
        if isinstance(parsed, str):
            self.last_outcome = _PCS.LastPlanOutcomeEnum.FAILURE
            self._reply(req, _PC.TypeEnum.FAILURE, parsed)
            self.op_mode = _VS.OperationModeEnum.SERVICE
            self._send_vehicle_state()
            self._to_ready()
            return
        spec, man_id, follow = parsed
        self._request = req
        self.plan_spec = spec
        self.plan_id = req.plan_id
        self._statistics = imcpy.PlanStatistics()
        self._statistics.plan_id = req.plan_id
        self._reply(req, _PC.TypeEnum.SUCCESS, "plan loaded")
        now = self.sim_clock.now()
        self.op_mode = _VS.OperationModeEnum.MANEUVER
        self.maneuver_stime = now
        self.maneuver_done = False
        self.last_error, self.last_error_time = "", -1.0
        self._send_vehicle_state()
        self.maneuver = FollowReferenceManeuver(follow, self.sim_config.followref, now)
        self._handle_event(self.maneuver.start_event())
        self.plan_state = _PCS.StateEnum.EXECUTING
        self.man_id = man_id
        self._send_plan_state()
        self._reply(req, _PC.TypeEnum.SUCCESS, f"{man_id}: executing maneuver")

    def _to_ready(self) -> None:
        self.plan_state = _PCS.StateEnum.READY
        self.man_id = ""
        self._send_plan_state()

    def _halt(self) -> None:
        self.maneuver = None
        self.maneuver_done = False
        self.kinematics.command = MotionCommand(mode="idle")

    def _stop_plan(self, req: _Request) -> None:
        if self.plan_state not in (_PCS.StateEnum.EXECUTING, _PCS.StateEnum.INITIALIZING):
            self._reply(req, _PC.TypeEnum.FAILURE, "no plan is running, request ignored")
            return
        # DUNE: VehicleState SERVICE, "OK", READY (a stopped plan counts as a failure)
        self._halt()
        self.op_mode = _VS.OperationModeEnum.SERVICE
        self._send_vehicle_state()
        self.last_outcome = _PCS.LastPlanOutcomeEnum.FAILURE
        self._reply(req, _PC.TypeEnum.SUCCESS, "OK")
        logger.info("%s: plan stopped", self.system_name)
        self._to_ready()

    def _plan_completed(self) -> None:
        # DUNE: VehicleState MANEUVER+DONE, "plan completed", READY/SUCCESS, SERVICE
        logger.info("%s: %s", self.system_name, MANDONE_INFO)
        self.maneuver_done = True
        self._send_vehicle_state()
        self._halt()
        self.last_outcome = _PCS.LastPlanOutcomeEnum.SUCCESS
        if self._request is not None:
            self._reply(self._request, _PC.TypeEnum.SUCCESS, "plan completed")
        self._to_ready()
        self.op_mode = _VS.OperationModeEnum.SERVICE
        self._send_vehicle_state()

    def _maneuver_error(self, error: str) -> None:
        # DUNE: VehicleState SERVICE with last_error, FAILURE reply, READY/FAILURE
        self._halt()
        self.last_error = f"FollowReference maneuver error: {error}"
        self.last_error_time = self.sim_clock.now()
        self.op_mode = _VS.OperationModeEnum.SERVICE
        self._send_vehicle_state()
        self.last_outcome = _PCS.LastPlanOutcomeEnum.FAILURE
        if self._request is not None:
            self._reply(self._request, _PC.TypeEnum.FAILURE, self.last_error)
        self._to_ready()

    def _entity_error(self, entity: str, error: str) -> None:
        # DUNE: VehicleState ERROR naming the entity, FAILURE reply, BLOCKED, then the
        # entity recovers: SERVICE (last_error kept) and READY
        self._halt()
        self.last_error = f"{entity}: {error}"
        self.last_error_time = self.sim_clock.now()
        self.op_mode = _VS.OperationModeEnum.ERROR
        self._send_vehicle_state(error_entities=entity)
        self.last_outcome = _PCS.LastPlanOutcomeEnum.FAILURE
        if self._request is not None:
            self._reply(self._request, _PC.TypeEnum.FAILURE, self.last_error)
        self.plan_state = _PCS.StateEnum.BLOCKED
        self.man_id = ""
        self._send_plan_state()
        self.op_mode = _VS.OperationModeEnum.SERVICE
        self._send_vehicle_state()
        self._to_ready()
