"""How a loopback IMC node makes itself known and finds the others.

The Announce (services ``imc+udp://127.0.0.1:PORT/``) is unicast to DUNE's discovery ports
127.0.0.1:30100-30104 and to any extra addresses, Heartbeats go to every known system, and
EntityList queries are answered. imcpy's `IMCBase` keeps the node table from the Announces
received; here are the lookups into it and the UDP destinations of a node.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

import imcpy
from imcpy.decorators import Subscribe
from imcpy.node import IMCNode

from auvsampler.imc.link_config import (
    ENTITY_ANNOUNCER,
    ENTITY_DAEMON,
    LinkConfig,
    is_loopback,
)
from auvsampler.imc.messages import ANY_ENTITY, BROADCAST_ID, format_entity_list


class NodeDiscovery:
    """Announce, Heartbeats and the node table of a `LoopbackActor` (mixed into it: its
    @Subscribe handler and the `update_announce` hook need the actor's class hierarchy)."""

    # provided by LoopbackActor and imcpy's IMCBase
    config: LinkConfig
    announce: imcpy.Announce
    entities: dict[str, int]
    _nodes: dict[tuple[int, str], IMCNode]
    _port_imc: int | None
    _port_discovery: int | None
    _stamp: Callable[[imcpy.Message, int, int | None, bool], None]
    _sendto: Callable[[bytes, Iterable[tuple[str, int]]], bool]
    send_to_system: Callable[[Any, imcpy.Message], bool]

    # ----------------------------------------------------------------- node table
    def nodes(self) -> list[IMCNode]:
        """Systems currently known (announced within the last minute)."""
        return list(self._nodes.values())

    def node_names(self, imc_id: int) -> list[str]:
        """The system names known under IMC id ``imc_id`` (several when systems share it)."""
        return [name for node_id, name in list(self._nodes) if node_id == imc_id]

    def find_node(self, sys_name: str) -> IMCNode | None:
        """The most recently announced node with this system name, or None."""
        matches = [n for n in self._nodes.values() if n.sys_name == sys_name]
        if not matches:
            return None
        return max(matches, key=lambda n: n.t_last_announce or 0.0)

    def node_addresses(self, node: IMCNode) -> list[tuple[str, int]]:
        """UDP destinations of a node: its loopback imc+udp services (or, when it announces
        only other addresses, the same ports on 127.0.0.1 unless allow_remote)."""
        services = node.services.get("imc+udp", [])
        out: list[tuple[str, int]] = []
        local = [(s.ip, s.port) for s in services if s.port and s.ip and is_loopback(s.ip)]
        if local:
            out = [("127.0.0.1" if h == "localhost" else h, p) for h, p in local]
        elif self.config.allow_remote:
            out = [(s.ip, s.port) for s in services if s.port and s.ip and s.ip != "0.0.0.0"]
        else:
            out = [("127.0.0.1", s.port) for s in services if s.port]
        return list(dict.fromkeys(out))

    # ----------------------------------------------------------------- Announce, Heartbeat
    def announce_targets(self) -> list[tuple[str, int]]:
        """Where the Announce goes: announce_ports on 127.0.0.1 plus announce_to."""
        own = {self._port_discovery, self._port_imc}
        targets = [("127.0.0.1", p) for p in self.config.announce_ports if p not in own]
        targets += [(h, p) for h, p in self.config.announce_to]
        return list(dict.fromkeys(targets))

    def update_announce(self, announce: imcpy.Announce) -> None:
        """Hook to fill position fields of the Announce (lat/lon radians, height)."""

    def _build_announce(self) -> imcpy.Announce:
        a = self.announce
        a.services = f"imc+udp://{self.config.host}:{self._port_imc}/"
        self.update_announce(a)
        a.src_ent = self.entities.get("Service Announcer", ENTITY_ANNOUNCER)
        return a

    first_announce_s: float | None = None
    """When the first Announce went out (monotonic seconds); None before."""

    def _send_announce(self) -> None:
        if self._port_imc is None:
            return
        a = self._build_announce()
        self._stamp(a, BROADCAST_ID, ANY_ENTITY, True)
        self._sendto(imcpy.Packet.serialize(a), self.announce_targets())
        if self.first_announce_s is None:
            self.first_announce_s = time.monotonic()

    def announce_to_node(self, node: IMCNode) -> None:
        """Send our Announce straight to a node's IMC port (speeds up mutual discovery)."""
        a = self._build_announce()
        self._stamp(a, node.src, ANY_ENTITY, True)
        self._sendto(imcpy.Packet.serialize(a), self.node_addresses(node))

    def _send_heartbeats(self) -> None:
        for node in list(self._nodes.values()):
            hb = imcpy.Heartbeat()
            hb.src_ent = self.entities.get("Daemon", ENTITY_DAEMON)
            self._stamp(hb, node.src, ANY_ENTITY, True)
            self._sendto(imcpy.Packet.serialize(hb), self.node_addresses(node))

    # ----------------------------------------------------------------- EntityList
    @Subscribe(imcpy.EntityList)
    def _answer_entity_query(self, msg: imcpy.EntityList) -> None:
        if msg.op != imcpy.EntityList.OperationEnum.QUERY:
            return
        reply = imcpy.EntityList()
        reply.op = imcpy.EntityList.OperationEnum.REPORT
        reply.list = format_entity_list(self.entities)
        reply.src_ent = ENTITY_DAEMON
        self.send_to_system(msg.src, reply)
