"""A small IMC vehicle that behaves on the wire like DUNE's simulated LAUV (lauv-simulator-1).

`VehicleSim` announces itself (type UUV), sends Heartbeats, EntityList and EstimatedState
(reference lat/lon plus x/y/z offsets, 2 Hz of simulated time), VehicleState and
PlanControlState, and hands PlanControl requests and References to its `PlanEngine`
(`auvsampler.vehicle_sim.plan`), which answers and runs FollowReference plans
(`auvsampler.vehicle_sim.followref`) as DUNE's Plan.Engine and Vehicle Supervisor do. A GpsFix of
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

from auvsampler.imc import (
    BROADCAST_ID,
    DUNE_DISCOVERY_PORTS,
    ENTITY_DAEMON,
    LinkConfig,
    LoopbackActor,
    check_lat_lon,
    format_entity_list,
    vehicle_imc_id,
)
from auvsampler.vehicle_sim.followref import FollowRefParams
from auvsampler.vehicle_sim.kinematics import AcceleratedClock, Kinematics, VehicleLimits
from auvsampler.vehicle_sim.plan import PlanEngine

logger = logging.getLogger("auvsampler.vehicle_sim")

_PC = imcpy.PlanControl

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
    clock_anchor_s: float | None = None
    """POSIX time at which the simulated clock reads wall time (see AcceleratedClock); None: it
    starts at the wall time the vehicle starts."""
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


class VehicleSim(LoopbackActor):
    """The built-in IMC vehicle. `await start()` in a running loop, or `run()`."""

    def __init__(self, config: VehicleSimConfig | None = None):
        self.sim_config = config or VehicleSimConfig()
        super().__init__(self.sim_config.link_config())
        self.entities = dict(ENTITIES)
        self.sim_clock = AcceleratedClock(self.sim_config.speed_factor,
                                  anchor_s=self.sim_config.clock_anchor_s)
        self.kinematics = Kinematics(self.sim_config.lat_deg, self.sim_config.lon_deg,
                                     self.sim_config.limits)
        self.plans = PlanEngine(self.system_name, self.sim_clock, self.kinematics,
                                self.sim_config.followref, self._emit)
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
        self.plans.tick(now)
        if now >= self._t_next_es:
            self._t_next_es = max(self._t_next_es + self.sim_config.estimated_state_period_s, now)
            self._emit(self.estimated_state(), "Navigation")
        if now >= self._t_next_vs:
            self._t_next_vs = max(self._t_next_vs + self.sim_config.vehicle_state_period_s, now)
            self.plans.send_vehicle_state()
        if now >= self._t_next_pcs:
            self._t_next_pcs = max(self._t_next_pcs + self.sim_config.plan_state_period_s, now)
            self.plans.send_plan_state()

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
        if msg.dst not in (self.imc_id, BROADCAST_ID) or self.plans.maneuver is None:
            return
        self.references_received += 1
        self.plans.on_reference(msg, self._advance())

    # ----------------------------------------------------------------- plan engine
    @Subscribe(imcpy.PlanControl)
    def _recv_plan_control(self, msg: imcpy.PlanControl) -> None:
        if msg.type != _PC.TypeEnum.REQUEST or msg.dst not in (self.imc_id, BROADCAST_ID):
            return
        self.plans.on_request(msg)
