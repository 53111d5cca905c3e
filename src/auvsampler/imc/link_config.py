"""Identity and UDP endpoints of a loopback IMC node.

`LinkConfig` names a node (system name, IMC id, system type, entity) and says where its
sockets go; `bind_udp` binds them. Ports follow DUNE's and imcpy's conventions (IMC 6001-6030,
discovery 30100-30104); addresses are loopback-only unless `allow_remote`.
"""

from __future__ import annotations

import ipaddress
import socket
from collections.abc import Iterable
from dataclasses import dataclass

import imcpy

from auvsampler.imc.messages import check_imc_id, derive_imc_id

DUNE_DISCOVERY_PORTS = (30100, 30101, 30102, 30103, 30104)
"""UDP ports DUNE's discovery listens on (first free one) and announces to."""
IMC_PORT_RANGE = (6001, 6030)
"""Ports imcpy and DUNE pick their IMC socket from when none is fixed."""

ENTITY_DAEMON = 0
ENTITY_ANNOUNCER = 1
ENTITY_MAIN = 2
"""Entity ids of a LoopbackActor: Daemon, Service Announcer and the actor's own entity."""


def is_loopback(host: str) -> bool:
    """True for a loopback IP address or "localhost"."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


@dataclass
class LinkConfig:
    """Identity and sockets of a LoopbackActor.

    Ports: ``None`` picks the first free port of the conventional range (IMC 6001-6030,
    discovery 30100-30104, as DUNE and imcpy do); ``0`` takes an ephemeral port (tests);
    any other value binds that port or fails with a clear error.
    """

    system_name: str
    imc_id: int | None = None
    """None: `derive_imc_id(system_name)` (a stable id in the CCU range 0x4000-0x7FFF)."""
    system_type: str = "CCU"
    """An imcpy.SystemType name: CCU, UUV, USV, ..."""
    entity_label: str = "Agent"
    """Label of the actor's own entity (id 2); FollowReference control_ent points at it."""
    host: str = "127.0.0.1"
    imc_port: int | None = None
    imc_port_range: tuple[int, int] = IMC_PORT_RANGE
    """Where `imc_port=None` searches for a free port."""
    discovery_port: int | None = None
    listen_discovery: bool = True
    """Listen for Announces on a discovery port (needed to hear DUNE's announcements)."""
    announce_ports: tuple[int, ...] = DUNE_DISCOVERY_PORTS
    """Ports on 127.0.0.1 the Announce is unicast to (DUNE's discovery ports by default)."""
    announce_to: tuple[tuple[str, int], ...] = ()
    """Extra (host, port) destinations of the Announce: peers' discovery or IMC ports."""
    announce_period_s: float = 5.0
    heartbeat_period_s: float = 1.0
    allow_remote: bool = False
    """Allow non-loopback addresses (a real vehicle on a network); off by default."""
    lsf_path: str | None = None
    """Write all IMC traffic of this actor to this LSF file (".gz" for gzip)."""
    lsf_compress_at_close: bool = False
    """Gzip the plain LSF file to ``lsf_path + ".gz"`` when the actor closes (DUNE's
    Data.lsf.gz), so it is written plain and flushed while the actor runs."""
    lsf_received: tuple[str, ...] | None = None
    """Names of the received message types the LSF log keeps (None: all). Everything sent is
    kept. DUNE sends its contacts hundreds of sensor and actuator messages a second."""

    def __post_init__(self) -> None:
        if not self.system_name or not isinstance(self.system_name, str):
            raise ValueError("system_name must be a non-empty string")
        if self.imc_id is None:
            self.imc_id = derive_imc_id(self.system_name)
        check_imc_id(self.imc_id)
        if not hasattr(imcpy.SystemType, self.system_type):
            raise ValueError(f"unknown IMC system type {self.system_type!r}")
        if not self.allow_remote:
            bad = [h for h in [self.host, *(h for h, _ in self.announce_to)] if not is_loopback(h)]
            if bad:
                raise ValueError(f"non-loopback address(es) {bad} need allow_remote=True")
        for port in [self.imc_port, self.discovery_port, *self.announce_ports,
                     *(p for _, p in self.announce_to)]:
            if port is not None and not (0 <= int(port) <= 65535):
                raise ValueError(f"invalid UDP port {port!r}")
        if self.announce_period_s <= 0 or self.heartbeat_period_s <= 0:
            raise ValueError("announce_period_s and heartbeat_period_s must be > 0")


def bind_udp(host: str, port: int | None, port_range: tuple[int, int]) -> socket.socket:
    """A non-blocking UDP socket bound to host:port (or the first free port of port_range)."""
    candidates: Iterable[int] = range(port_range[0], port_range[1] + 1) if port is None else [port]
    last_error: OSError | None = None
    for candidate in candidates:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((host, candidate))
        except OSError as exc:
            sock.close()
            last_error = exc
            continue
        sock.setblocking(False)
        return sock
    if port is None:
        raise RuntimeError(f"no free UDP port on {host} in {port_range[0]}-{port_range[1]}")
    raise RuntimeError(f"cannot bind UDP {host}:{port}: {last_error}")
