"""IMC link layer: loopback-only imcpy actors and a vehicle link built on them.

`LoopbackActor` is an imcpy `IMCBase` that
- binds its UDP sockets to 127.0.0.1 only (no multicast, nothing on other interfaces),
- has its own IMC id and system name (the id is derived from the name unless given),
- announces itself (services ``imc+udp://127.0.0.1:PORT/``) by unicast to DUNE's discovery
  ports 127.0.0.1:30100-30104 and to any extra addresses, and sends Heartbeats at 1 Hz to
  every system it knows,
- runs inside an asyncio loop it does not own (`await start()` / `await close()`), or owns
  one with `run()`; `close()` cancels only its own tasks,
- writes every packet it sends or receives to an LSF log when asked (`LinkConfig.lsf_path`),
- offers `run_blocking()` so heavy work (GP, planning) runs in an executor thread, never in
  a handler.

`VehicleLink` adds one vehicle, found by system name: its position (EstimatedState through
`imcpy.coordinates.toWGS84`), FollowRefState, VehicleState, PlanControl, PlanControlState and
EntityList, and the commands a FollowReference mission needs (GpsFix placement, plan start with
retries, References re-sent so the maneuver never times out, MANDONE, plan stop).

Every method runs on the actor's event-loop thread; from another thread use `call_threadsafe`.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import enum
import functools
import inspect
import ipaddress
import logging
import math
import signal
import socket
import threading
import time
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import imcpy
from imcpy.actors import IMCBase
from imcpy.decorators import Periodic, RunOnce, Subscribe
from imcpy.exception import AmbiguousKeyError
from imcpy.node import IMCNode

from auvsampler.imc.lsf import LsfWriter
from auvsampler.imc.messages import (
    ANY_ENTITY,
    BROADCAST_ID,
    Position,
    build_follow_reference_start,
    build_gps_fix,
    build_plan_stop,
    build_reference,
    check_imc_id,
    derive_imc_id,
    format_entity_list,
    parse_entity_list,
    position_from_estimated_state,
)

logger = logging.getLogger("auvsampler.imc")

#: How long ``close()`` waits for the actor's cancelled tasks to finish.
CLOSE_TIMEOUT_S = 5.0

DUNE_DISCOVERY_PORTS = (30100, 30101, 30102, 30103, 30104)
"""UDP ports DUNE's discovery listens on (first free one) and announces to."""
IMC_PORT_RANGE = (6001, 6030)
"""Ports imcpy and DUNE pick their IMC socket from when none is fixed."""

ENTITY_DAEMON = 0
ENTITY_ANNOUNCER = 1
ENTITY_MAIN = 2
"""Entity ids of a LoopbackActor: Daemon, Service Announcer and the actor's own entity."""

_M = TypeVar("_M", bound=imcpy.Message)
_PCS = imcpy.PlanControlState.StateEnum
_PC = imcpy.PlanControl
_FRS = imcpy.FollowRefState.StateEnum


def _is_loopback(host: str) -> bool:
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
            bad = [h for h in [self.host, *(h for h, _ in self.announce_to)] if not _is_loopback(h)]
            if bad:
                raise ValueError(f"non-loopback address(es) {bad} need allow_remote=True")
        for port in [self.imc_port, self.discovery_port, *self.announce_ports,
                     *(p for _, p in self.announce_to)]:
            if port is not None and not (0 <= int(port) <= 65535):
                raise ValueError(f"invalid UDP port {port!r}")
        if self.announce_period_s <= 0 or self.heartbeat_period_s <= 0:
            raise ValueError("announce_period_s and heartbeat_period_s must be > 0")


def _bind_udp(host: str, port: int | None, port_range: tuple[int, int]) -> socket.socket:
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


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, actor: LoopbackActor, channel: str):
        self.actor = actor
        self.channel = channel

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.actor._on_datagram(data, addr, self.channel)

    def error_received(self, exc: Exception) -> None:
        # ICMP port-unreachable for an announce to a port nobody listens on: expected.
        logger.debug("%s: UDP error on %s socket: %s", self.actor.system_name, self.channel, exc)


class LoopbackActor(IMCBase):
    """An imcpy actor confined to loopback with its own identity. Subclass it and add
    ``@Subscribe``/``@Periodic``/``@RunOnce`` handlers as with any imcpy actor."""

    def __init__(self, config: LinkConfig):
        super().__init__(imc_id=config.imc_id)
        self.config = config
        self.announce.sys_name = config.system_name
        self.announce.sys_type = getattr(imcpy.SystemType, config.system_type)
        self.announce.owner = BROADCAST_ID
        self.announce.src_ent = ENTITY_ANNOUNCER
        self.entities = {"Daemon": ENTITY_DAEMON, "Service Announcer": ENTITY_ANNOUNCER,
                         config.entity_label: ENTITY_MAIN}
        self._transports: dict[str, asyncio.DatagramTransport] = {}
        self._tasks: set[asyncio.Task[Any]] = set()
        self._pending_periodic: list[tuple[Callable[[], Any], float, str]] = []
        self._waiters: list[tuple[type, Callable[[Any], bool] | None, asyncio.Future[Any]]] = []
        self._executor: concurrent.futures.ThreadPoolExecutor | None = None
        self._stop_event: asyncio.Event | None = None
        self._closed = False
        self._lsf: LsfWriter | None = None
        self._port_discovery: int | None = None
        self.packets_in = 0
        self.packets_out = 0
        self.bad_packets = 0

    # ----------------------------------------------------------------- identity, clock
    @property
    def system_name(self) -> str:
        return self.config.system_name

    @property
    def imc_port(self) -> int | None:
        """The bound IMC port (None before start)."""
        return self._port_imc

    @property
    def discovery_port(self) -> int | None:
        """The bound discovery port (None before start or when not listening)."""
        return self._port_discovery

    @property
    def is_running(self) -> bool:
        return self._loop is not None and not self._closed

    def clock(self) -> float:
        """Time stamped on outgoing messages, seconds since the epoch (wall clock here)."""
        return time.time()

    # ----------------------------------------------------------------- lifecycle
    async def start(self) -> None:
        """Bind the sockets and start handlers and periodic tasks on the running loop."""
        if self._loop is not None:
            raise RuntimeError(f"{self.system_name}: actor already started")
        loop = asyncio.get_running_loop()
        self._loop = loop
        self._stop_event = asyncio.Event()
        self.t_start = time.time()
        cfg = self.config
        if cfg.lsf_path:
            self._lsf = LsfWriter(cfg.lsf_path, src_id=self.imc_id)
        self._collect_handlers()
        imc_sock = _bind_udp(cfg.host, cfg.imc_port, cfg.imc_port_range)
        self._port_imc = imc_sock.getsockname()[1]
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Datagrams(self, "imc"), sock=imc_sock)
        self._transports["imc"] = transport  # type: ignore[assignment]
        if cfg.listen_discovery:
            span = (DUNE_DISCOVERY_PORTS[0], DUNE_DISCOVERY_PORTS[-1])
            disc_sock = _bind_udp(cfg.host, cfg.discovery_port, span)
            self._port_discovery = disc_sock.getsockname()[1]
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Datagrams(self, "discovery"), sock=disc_sock)
            self._transports["discovery"] = transport  # type: ignore[assignment]
        self.add_periodic(self._send_announce, cfg.announce_period_s, "announce")
        self.add_periodic(self._send_heartbeats, cfg.heartbeat_period_s, "heartbeat")
        for fn, period_s, name in self._pending_periodic:
            self._spawn(self._periodic(fn, period_s), name)
        self._pending_periodic.clear()
        logger.info("%s (0x%04X) on %s imc:%s discovery:%s", self.system_name, self.imc_id,
                    cfg.host, self._port_imc, self._port_discovery)
        self.on_started()

    async def close(self) -> None:
        """Cancel this actor's tasks, close its sockets and log. Idempotent."""
        if self._closed:
            return
        self._closed = True
        current = asyncio.current_task()
        tasks = [t for t in self._tasks if t is not current]
        for task in tasks:
            task.cancel()
        if tasks:
            # bounded: a task that swallows its cancellation must not hang the shutdown
            _, pending = await asyncio.wait(tasks, timeout=CLOSE_TIMEOUT_S)
            for task in pending:
                logger.warning("%s: task %s did not stop within %.0f s", self.system_name,
                               task.get_name(), CLOSE_TIMEOUT_S)
        self._tasks.clear()
        for transport in self._transports.values():
            transport.close()
        self._transports.clear()
        for _, _, fut in self._waiters:
            if not fut.done():
                fut.cancel()
        self._waiters.clear()
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
        if self._lsf is not None:
            self._lsf.close()
        if self._stop_event is not None:
            self._stop_event.set()

    def stop(self) -> None:
        """Ask the actor to stop (thread-safe). Unlike imcpy's, it cancels only its own tasks."""
        loop = self._loop
        if loop is None or self._closed:
            return

        def _request() -> None:
            if self._stop_event is not None:
                self._stop_event.set()

        if loop.is_running():
            try:
                running = asyncio.get_running_loop()
            except RuntimeError:
                running = None
            if running is loop:
                _request()
            else:
                loop.call_soon_threadsafe(_request)

    async def serve_forever(self, ready: Callable[[], None] | None = None) -> None:
        """start(), call `ready()`, wait until stop() (or SIGINT/SIGTERM), then close()."""
        await self.start()
        if ready is not None:
            ready()
        loop = asyncio.get_running_loop()
        installed: list[int] = []
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                try:
                    loop.add_signal_handler(sig, self.stop)
                    installed.append(sig)
                except (NotImplementedError, RuntimeError):
                    pass
        try:
            assert self._stop_event is not None
            await self._stop_event.wait()
        finally:
            for sig in installed:
                loop.remove_signal_handler(sig)
            await self.close()

    def run(self) -> None:
        """Own an event loop and serve until stopped (the CLI entry point)."""
        asyncio.run(self.serve_forever())

    def on_started(self) -> None:
        """Hook: called once the sockets are bound."""

    # ----------------------------------------------------------------- tasks
    def add_periodic(self, fn: Callable[[], Any], period_s: float, name: str | None = None) -> None:
        """Call `fn` (plain or async) every `period_s` seconds of wall time while running."""
        if not (period_s > 0 and math.isfinite(period_s)):
            raise ValueError(f"period_s must be > 0, got {period_s!r}")
        label = name or getattr(fn, "__qualname__", repr(fn))
        if self._loop is None:
            self._pending_periodic.append((fn, period_s, label))
        else:
            self._spawn(self._periodic(fn, period_s), label)

    def _spawn(self, coro: Awaitable[Any], name: str) -> asyncio.Task[Any]:
        task = asyncio.ensure_future(coro)
        task.set_name(f"{self.system_name}:{name}")
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    async def _periodic(self, fn: Callable[[], Any], period_s: float) -> None:
        loop = asyncio.get_running_loop()
        while True:
            t0 = loop.time()
            try:
                result = fn()
                if inspect.isawaitable(result):
                    await result
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # a failing handler must not kill the actor
                self.on_exception(loc=getattr(fn, "__qualname__", repr(fn)), exc=exc)
            await asyncio.sleep(max(0.0, period_s - (loop.time() - t0)))

    async def _run_once(self, fn: Callable[[], Any], delay_s: float) -> None:
        await asyncio.sleep(delay_s)
        try:
            result = fn()
            if inspect.isawaitable(result):
                await result
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            self.on_exception(loc=getattr(fn, "__qualname__", repr(fn)), exc=exc)

    def _collect_handlers(self) -> None:
        """Gather imcpy decorators (@Subscribe, @Periodic, @RunOnce) of this instance."""
        self._subs = {}
        for _, method in inspect.getmembers(self, lambda m: hasattr(m, "_decorators")):
            for deco in method._decorators:
                if isinstance(deco, Subscribe):
                    for msg_type in deco.subs:
                        self._subs.setdefault(msg_type, []).append(method)
                elif isinstance(deco, Periodic):
                    self._pending_periodic.append((method, float(deco.dt), method.__qualname__))
                elif isinstance(deco, RunOnce):
                    self._spawn(self._run_once(method, float(deco.delay)), method.__qualname__)
        order = [cls.__qualname__ for cls in inspect.getmro(type(self))]

        def rank(m: Any) -> int:
            owner = m.__qualname__.split(".")[0]
            return -order.index(owner) if owner in order else 0

        for methods in self._subs.values():
            methods.sort(key=rank)

    async def run_blocking(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """Run a heavy call (GP update, planning) in the actor's worker thread and await it.

        One worker thread per actor: calls run in order, the event loop keeps serving
        messages meanwhile.
        """
        if self._loop is None:
            raise RuntimeError("actor not started")
        if self._executor is None:
            self._executor = concurrent.futures.ThreadPoolExecutor(
                max_workers=1, thread_name_prefix=f"{self.system_name}-work")
        return await self._loop.run_in_executor(
            self._executor, functools.partial(fn, *args, **kwargs))

    def call_threadsafe(self, fn: Callable[..., Any], *args: Any) -> None:
        """Schedule fn(*args) on the actor's loop from any thread."""
        if self._loop is None:
            raise RuntimeError("actor not started")
        self._loop.call_soon_threadsafe(fn, *args)

    # ----------------------------------------------------------------- receiving
    def accept_message(self, msg: imcpy.Message, addr: tuple[str, int]) -> bool:
        """Filter hook for incoming messages (after decoding); default: accept all."""
        return True

    def _on_datagram(self, data: bytes, addr: tuple[str, int], channel: str) -> None:
        if self._closed:
            return
        if not self.config.allow_remote and not _is_loopback(addr[0]):
            return
        try:
            msg = imcpy.Packet.deserialize(data)
        except RuntimeError as exc:
            self.bad_packets += 1
            logger.debug("%s: undecodable packet from %s: %s", self.system_name, addr, exc)
            return
        if msg is None:
            self.bad_packets += 1
            return
        if msg.src == self.imc_id:
            if isinstance(msg, imcpy.Announce) and msg.sys_name != self.system_name:
                logger.warning("%s: system %r announces our IMC id 0x%04X", self.system_name,
                               msg.sys_name, self.imc_id)
            return
        if channel == "discovery" and not isinstance(msg, imcpy.Announce):
            return
        self.packets_in += 1
        if self._lsf is not None and (self.config.lsf_received is None
                                      or msg.msg_name in self.config.lsf_received):
            self._lsf.write_packet(data)
        if not self.accept_message(msg, addr):
            return
        self.post_message(msg)

    def post_message(self, msg: imcpy.Message) -> None:
        super().post_message(msg)
        if self._waiters:
            self._resolve_waiters(msg)

    def _resolve_waiters(self, msg: imcpy.Message) -> None:
        keep = []
        for msg_type, predicate, fut in self._waiters:
            if fut.done():
                continue
            if isinstance(msg, msg_type):
                try:
                    hit = predicate is None or bool(predicate(msg))
                except Exception as exc:
                    fut.set_exception(exc)
                    continue
                if hit:
                    fut.set_result(msg)
                    continue
            keep.append((msg_type, predicate, fut))
        self._waiters = keep

    async def wait_for(self, msg_type: type[_M], predicate: Callable[[_M], bool] | None = None,
                       timeout_s: float = 10.0) -> _M:
        """Await the next received message of `msg_type` satisfying `predicate`.

        Raises TimeoutError with a message naming what was awaited.
        """
        if self._loop is None:
            raise RuntimeError("actor not started")
        fut: asyncio.Future[_M] = self._loop.create_future()
        self._waiters.append((msg_type, predicate, fut))
        try:
            return await asyncio.wait_for(fut, timeout_s)
        except TimeoutError:
            raise TimeoutError(f"{self.system_name}: no {msg_type.__name__} matching the "
                               f"condition within {timeout_s} s") from None

    async def wait_until(self, condition: Callable[[], bool], timeout_s: float = 10.0,
                         poll_s: float = 0.02, what: str = "condition") -> None:
        """Poll `condition()` until true; TimeoutError naming `what` after `timeout_s`."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not condition():
            if loop.time() >= deadline:
                raise TimeoutError(f"{self.system_name}: {what} not met within {timeout_s} s")
            await asyncio.sleep(poll_s)

    @Subscribe(imcpy.EntityList)
    def _answer_entity_query(self, msg: imcpy.EntityList) -> None:
        if msg.op != imcpy.EntityList.OperationEnum.QUERY:
            return
        reply = imcpy.EntityList()
        reply.op = imcpy.EntityList.OperationEnum.REPORT
        reply.list = format_entity_list(self.entities)
        reply.src_ent = ENTITY_DAEMON
        self.send_to_system(msg.src, reply)

    # ----------------------------------------------------------------- sending
    def node_addresses(self, node: IMCNode) -> list[tuple[str, int]]:
        """UDP destinations of a node: its loopback imc+udp services (or, when it announces
        only other addresses, the same ports on 127.0.0.1 unless allow_remote)."""
        services = node.services.get("imc+udp", [])
        out: list[tuple[str, int]] = []
        local = [(s.ip, s.port) for s in services if s.port and s.ip and _is_loopback(s.ip)]
        if local:
            out = [("127.0.0.1" if h == "localhost" else h, p) for h, p in local]
        elif self.config.allow_remote:
            out = [(s.ip, s.port) for s in services if s.port and s.ip and s.ip != "0.0.0.0"]
        else:
            out = [("127.0.0.1", s.port) for s in services if s.port]
        return list(dict.fromkeys(out))

    def _stamp(self, msg: imcpy.Message, dst: int, dst_ent: int | None,
               set_timestamp: bool) -> None:
        msg.src = self.imc_id
        if msg.src_ent == ANY_ENTITY:
            msg.src_ent = ENTITY_MAIN
        msg.dst = dst
        if dst_ent is not None:
            msg.dst_ent = dst_ent
        if set_timestamp or msg.timestamp < 0:
            msg.timestamp = self.clock()

    def _sendto(self, data: bytes, addrs: Iterable[tuple[str, int]]) -> bool:
        transport = self._transports.get("imc")
        if transport is None or transport.is_closing():
            return False
        sent = False
        for addr in addrs:
            try:
                transport.sendto(data, addr)
                sent = True
            except OSError as exc:
                logger.debug("%s: send to %s failed: %s", self.system_name, addr, exc)
        if sent:
            self.packets_out += 1
            if self._lsf is not None:
                self._lsf.write_packet(data)
        return sent

    def send(self, node_id: Any, msg: imcpy.Message, set_timestamp: bool = True,
             ignore_local: bool = True, dst_ent: int | None = ANY_ENTITY) -> bool:
        """Send to a known system (IMC id, name, (id, name) or IMCNode).

        Raises KeyError if the system is not known (has not announced itself).
        Returns False when the actor is not running.
        """
        node = self.resolve_node_id(node_id)
        self._stamp(msg, node.src, dst_ent, set_timestamp)
        return self._sendto(imcpy.Packet.serialize(msg), self.node_addresses(node))

    def send_to_system(self, node_id: Any, msg: imcpy.Message) -> bool:
        """Like send() but returns False instead of raising for an unknown system."""
        try:
            return self.send(node_id, msg)
        except (KeyError, AmbiguousKeyError):
            return False

    def send_to_address(self, msg: imcpy.Message, host: str, port: int,
                        dst: int = BROADCAST_ID) -> bool:
        """Send to a raw UDP address (loopback unless allow_remote)."""
        if not self.config.allow_remote and not _is_loopback(host):
            raise ValueError(f"{host} is not a loopback address (allow_remote is off)")
        self._stamp(msg, dst, None, True)
        return self._sendto(imcpy.Packet.serialize(msg), [(host, port)])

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

    def _send_announce(self) -> None:
        if self._port_imc is None:
            return
        a = self._build_announce()
        self._stamp(a, BROADCAST_ID, ANY_ENTITY, True)
        self._sendto(imcpy.Packet.serialize(a), self.announce_targets())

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

    def nodes(self) -> list[IMCNode]:
        """Systems currently known (announced within the last minute)."""
        return list(self._nodes.values())

    def find_node(self, sys_name: str) -> IMCNode | None:
        """The most recently announced node with this system name, or None."""
        matches = [n for n in self._nodes.values() if n.sys_name == sys_name]
        if not matches:
            return None
        return max(matches, key=lambda n: n.t_last_announce or 0.0)

    def on_exception(self, loc: str, exc: Exception) -> None:
        logger.error("%s: uncaught %s in %s: %s", self.system_name, type(exc).__name__, loc, exc,
                     exc_info=exc)


class SessionPhase(enum.Enum):
    """Life of a FollowReference plan as seen by the controlling side."""

    IDLE = "idle"
    STARTING = "starting"
    """PlanControl START sent, no FollowRefState for us yet (START is re-sent)."""
    FOLLOWING = "following"
    """The maneuver is ours: References are accepted."""
    FINISHING = "finishing"
    """MANDONE or STOP sent, waiting for the plan to end."""
    ENDED = "ended"


@dataclass
class FollowRefSession:
    """Bookkeeping of one FollowReference plan."""

    plan_id: str
    timeout_s: float
    loiter_radius_m: float
    altitude_interval_m: float
    request_id: int
    phase: SessionPhase = SessionPhase.STARTING
    start_attempts: int = 0
    t_start_sent: float = 0.0
    last_reference: imcpy.Reference | None = None
    t_reference_sent: float = 0.0
    references_sent: int = 0
    last_follow_ref_state: imcpy.FollowRefState | None = None
    timed_out: bool = False
    stop_requested: bool = False
    outcome: str = ""
    """success, failure, timeout, stopped, rejected or lost once ENDED."""
    info: str = ""
    replies: list[str] = field(default_factory=list)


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
        self.last_plan_control: imcpy.PlanControl | None = None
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
        node = self._nodes.get(node_id)
        if node is not None:
            self.announce_to_node(node)
            self._query_entities(node)
        self.on_vehicle_found(src)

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
        if s is not None and ours and s.phase is not SessionPhase.ENDED:
            s.last_follow_ref_state = msg
            if s.phase is SessionPhase.STARTING:
                s.phase = SessionPhase.FOLLOWING
                logger.info("%s: FollowReference %r active on %s", self.system_name,
                            s.plan_id, self.vehicle_name)
            if msg.state == _FRS.TIMEOUT:
                s.timed_out = True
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
        self.last_plan_control = msg
        s = self.session
        if s is not None and s.phase is not SessionPhase.ENDED and msg.dst in (
                self.imc_id, BROADCAST_ID):
            s.replies.append(msg.info)
            if msg.type == _PC.TypeEnum.FAILURE:
                s.info = msg.info
                if (s.phase is SessionPhase.STARTING and msg.request_id == s.request_id
                        and msg.op == _PC.OperationEnum.START):
                    self._end_session("rejected", msg.info)
            elif msg.type == _PC.TypeEnum.SUCCESS and s.phase is SessionPhase.FINISHING:
                s.info = msg.info
        self.on_plan_control(msg)

    @Subscribe(imcpy.PlanControlState)
    def _recv_plan_control_state(self, msg: imcpy.PlanControlState) -> None:
        if not self._from_vehicle(msg):
            return
        self.plan_control_state = msg
        s = self.session
        if (s is not None and s.phase in (SessionPhase.FOLLOWING, SessionPhase.FINISHING)
                and msg.state in (_PCS.READY, _PCS.BLOCKED)):
            if s.stop_requested:
                outcome = "stopped"
            elif s.timed_out:
                outcome = "timeout"
            elif msg.last_outcome == imcpy.PlanControlState.LastPlanOutcomeEnum.SUCCESS:
                outcome = "success"
            else:
                outcome = "failure"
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
        # validate before replacing the current session
        pc = build_follow_reference_start(plan_id, self.imc_id, ENTITY_MAIN, timeout_s,
                                          loiter_radius_m, altitude_interval_m,
                                          session.request_id)
        self.session = session
        self._send_start(node, pc)
        return session

    def _send_start(self, node: IMCNode, pc: imcpy.PlanControl | None = None) -> None:
        s = self.session
        assert s is not None
        if pc is None:
            s.request_id = self.next_request_id()
            pc = build_follow_reference_start(s.plan_id, self.imc_id, ENTITY_MAIN, s.timeout_s,
                                              s.loiter_radius_m, s.altitude_interval_m,
                                              s.request_id)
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
        if self.session is not None and self.session.phase is not SessionPhase.ENDED:
            self.session.stop_requested = True
            self.session.phase = SessionPhase.FINISHING
        self.send(node, build_plan_stop(plan_id, req))
        return req

    def _end_session(self, outcome: str, info: str) -> None:
        s = self.session
        if s is None or s.phase is SessionPhase.ENDED:
            return
        s.phase = SessionPhase.ENDED
        s.outcome = outcome
        s.info = info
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
        if s.phase is SessionPhase.STARTING and now - s.t_start_sent >= self.start_retry_s:
            logger.info("%s: no FollowRefState yet, re-sending START (%d)", self.system_name,
                        s.start_attempts)
            self._send_start(node)
        elif (s.phase in (SessionPhase.FOLLOWING, SessionPhase.FINISHING)
              and s.last_reference is not None and not s.stop_requested
              and now - s.t_reference_sent >= self.reference_resend_wall_s):
            self._transmit_reference()
