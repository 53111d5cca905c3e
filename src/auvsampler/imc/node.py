"""`LoopbackActor`: an imcpy actor confined to loopback, with its own identity.

It is an imcpy `IMCBase` that
- binds its UDP sockets to 127.0.0.1 only (no multicast, nothing on other interfaces), as
  its `LinkConfig` says (`auvsampler.imc.link_config`),
- has its own IMC id and system name (the id is derived from the name unless given),
- announces itself and sends Heartbeats at 1 Hz to every system it knows
  (`auvsampler.imc.node_discovery`),
- runs inside an asyncio loop it does not own (`await start()` / `await close()`), or owns
  one with `run()`; `close()` cancels only its own tasks (`auvsampler.imc.actor_tasks`),
- writes every packet it sends or receives to an LSF log when asked (`LinkConfig.lsf_path`,
  gzipped at close with `lsf_compress_at_close`),
- offers `run_blocking()` so heavy work (GP, planning) runs in an executor thread, never in
  a handler, and `wait_for()` / `wait_until()` to await a message or a condition.

Every method runs on the actor's event-loop thread; from another thread, schedule the call on
that loop with `call_threadsafe()` (or `call_later_threadsafe()`, `run_on_loop()`), and run a
coroutine as one of the actor's tasks with `spawn()`. `loop` and `closed` say whether the actor
runs; `node_names()` looks a system up by IMC id in the node table.
"""

from __future__ import annotations

import asyncio
import functools
import inspect
import logging
import math
import signal
import threading
import time
from collections.abc import Awaitable, Callable, Iterable
from typing import Any, TypeVar

import imcpy
from imcpy.decorators import Periodic, RunOnce, Subscribe
from imcpy.exception import AmbiguousKeyError

from auvsampler.imc.actor_tasks import ActorTasks
from auvsampler.imc.imcpy_base import IMCBase
from auvsampler.imc.inbound import malformed
from auvsampler.imc.link_config import (
    DUNE_DISCOVERY_PORTS,
    ENTITY_ANNOUNCER,
    ENTITY_DAEMON,
    ENTITY_MAIN,
    LinkConfig,
    bind_udp,
    is_loopback,
)
from auvsampler.imc.lsf import LsfWriter
from auvsampler.imc.messages import ANY_ENTITY, BROADCAST_ID
from auvsampler.imc.node_discovery import NodeDiscovery
from auvsampler.imc.waiters import MessageWaiters

logger = logging.getLogger("auvsampler.imc")

#: How long ``close()`` waits for the actor's cancelled tasks to finish.
CLOSE_TIMEOUT_S = 5.0

_M = TypeVar("_M", bound=imcpy.Message)


def announced_udp_ports(services: str) -> list[int]:
    """The ports of the ``imc+udp://HOST:PORT/`` services of an Announce."""
    ports = []
    for service in services.split(";"):
        scheme, _, rest = service.strip().partition("://")
        port = rest.rstrip("/").rpartition(":")[2]
        if scheme == "imc+udp" and port.isdigit():
            ports.append(int(port))
    return ports


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, actor: LoopbackActor, channel: str):
        self.actor = actor
        self.channel = channel

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.actor._on_datagram(data, addr, self.channel)

    def error_received(self, exc: Exception) -> None:
        # ICMP port-unreachable for an announce to a port nobody listens on: expected.
        logger.debug("%s: UDP error on %s socket: %s", self.actor.system_name, self.channel, exc)


class LoopbackActor(NodeDiscovery, IMCBase):
    """An imcpy actor confined to loopback with its own identity. Subclass it and add
    ``@Subscribe``/``@Periodic``/``@RunOnce`` handlers as with any imcpy actor."""

    _loop: asyncio.AbstractEventLoop | None  # set by imcpy's IMCBase (None), then by start()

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
        self._tasks = ActorTasks(config.system_name, self.on_exception)
        self._waiters = MessageWaiters()
        self._stop_event: asyncio.Event | None = None
        self._closed = False
        self._lsf: LsfWriter | None = None
        self._port_discovery: int | None = None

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

    @property
    def loop(self) -> asyncio.AbstractEventLoop | None:
        """The event loop the actor runs on (None before start())."""
        return self._loop

    @property
    def closed(self) -> bool:
        """Whether close() has begun: no more messages are handled or sent."""
        return self._closed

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
            self._lsf = LsfWriter(cfg.lsf_path, src_id=self.imc_id,
                                  compress_at_close=cfg.lsf_compress_at_close)
        self._collect_handlers()
        imc_sock = bind_udp(cfg.host, cfg.imc_port, cfg.imc_port_range)
        self._port_imc = imc_sock.getsockname()[1]
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Datagrams(self, "imc"), sock=imc_sock)
        self._transports["imc"] = transport
        if cfg.listen_discovery:
            span = (DUNE_DISCOVERY_PORTS[0], DUNE_DISCOVERY_PORTS[-1])
            disc_sock = bind_udp(cfg.host, cfg.discovery_port, span)
            self._port_discovery = disc_sock.getsockname()[1]
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Datagrams(self, "discovery"), sock=disc_sock)
            self._transports["discovery"] = transport
        self.add_periodic(self._send_announce, cfg.announce_period_s, "announce")
        self.add_periodic(self._send_heartbeats, cfg.heartbeat_period_s, "heartbeat")
        self._tasks.spawn_deferred()
        logger.info("%s (0x%04X) on %s imc:%s discovery:%s", self.system_name, self.imc_id,
                    cfg.host, self._port_imc, self._port_discovery)
        self.on_started()

    async def close(self) -> None:
        """Cancel this actor's tasks, close its sockets and log. Idempotent."""
        if self._closed:
            return
        self._closed = True
        await self._tasks.cancel(CLOSE_TIMEOUT_S)
        for transport in self._transports.values():
            transport.close()
        self._transports.clear()
        self._waiters.cancel_all()
        self._tasks.shutdown_worker()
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
        installed: list[signal.Signals] = []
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
            self._tasks.deferred.append((fn, period_s, label))
        else:
            self._tasks.spawn_periodic(fn, period_s, label)

    def spawn(self, coro: Awaitable[Any], name: str) -> asyncio.Task[Any]:
        """Run `coro` as a task of this actor (cancelled by close()); on the loop's thread."""
        return self._tasks.spawn(coro, name)

    def call_threadsafe(self, fn: Callable[..., Any], *args: Any) -> bool:
        """Schedule `fn(*args)` on the actor's loop, from any thread. False, and nothing
        scheduled, before start() or once closed."""
        loop = self._loop
        if loop is None or self._closed:
            return False
        loop.call_soon_threadsafe(fn, *args)
        return True

    def call_later_threadsafe(self, delay_s: float, fn: Callable[..., Any], *args: Any) -> bool:
        """Schedule `fn(*args)` on the actor's loop `delay_s` wall seconds from now, from any
        thread. False, and nothing scheduled, before start() or once closed."""
        loop = self._loop
        if loop is None or self._closed:
            return False
        loop.call_soon_threadsafe(loop.call_later, delay_s, fn, *args)
        return True

    def run_on_loop(self, fn: Callable[[], Any]) -> bool:
        """Call `fn()` on the actor's loop: at once when called on the loop's thread, else
        scheduled (thread-safe). False, and nothing called, before start() or once closed."""
        loop = self._loop
        if loop is None or self._closed:
            return False
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            fn()
        else:
            loop.call_soon_threadsafe(fn)
        return True

    def _collect_handlers(self) -> None:
        """Gather imcpy decorators (@Subscribe, @Periodic, @RunOnce) of this instance."""
        self._subs: dict[type, list[Callable[..., Any]]] = {}
        for _, method in inspect.getmembers(self, lambda m: hasattr(m, "_decorators")):
            for deco in method._decorators:
                if isinstance(deco, Subscribe):
                    for msg_type in deco.subs:
                        self._subs.setdefault(msg_type, []).append(method)
                elif isinstance(deco, Periodic):
                    self._tasks.deferred.append((method, float(deco.dt), method.__qualname__))
                elif isinstance(deco, RunOnce):
                    self._tasks.spawn_once(method, float(deco.delay), method.__qualname__)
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
        return await self._tasks.run_blocking(self._loop, functools.partial(fn, *args, **kwargs))

    # ----------------------------------------------------------------- receiving
    def accept_message(self, msg: imcpy.Message, addr: tuple[str, int]) -> bool:
        """Filter hook for incoming messages (after decoding); default: accept all."""
        return True

    def _on_datagram(self, data: bytes, addr: tuple[str, int], channel: str) -> None:
        if self._closed:
            return
        if not self.config.allow_remote and not is_loopback(addr[0]):
            return
        try:
            msg = imcpy.Packet.deserialize(data)
        except RuntimeError as exc:
            logger.debug("%s: undecodable packet from %s: %s", self.system_name, addr, exc)
            return
        if msg is None:
            return
        if msg.src == self.imc_id:
            if isinstance(msg, imcpy.Announce) and msg.sys_name != self.system_name:
                logger.warning("%s: system %r announces our IMC id 0x%04X", self.system_name,
                               msg.sys_name, self.imc_id)
            elif isinstance(msg, imcpy.Announce):
                ports = announced_udp_ports(msg.services)
                if ports and self._port_imc not in ports:  # not our own Announce come back
                    self.on_namesake(ports)
            return
        if channel == "discovery" and not isinstance(msg, imcpy.Announce):
            return
        if self._lsf is not None and (self.config.lsf_received is None
                                      or msg.msg_name in self.config.lsf_received):
            self._lsf.write_packet(data)
        problem = malformed(msg)
        if problem is not None:
            logger.debug("%s: dropped %s from %s: %s", self.system_name, msg.msg_name, addr,
                         problem)
            return
        if not self.accept_message(msg, addr):
            return
        self.post_message(msg)

    def on_namesake(self, imc_ports: list[int]) -> None:
        """Hook: another system with our name and IMC id announces itself (listening on
        ``imc_ports``): a second process of the same identity."""

    def post_message(self, msg: imcpy.Message) -> None:
        super().post_message(msg)
        if self._waiters:
            self._waiters.resolve(msg)

    async def wait_for(self, msg_type: type[_M], predicate: Callable[[_M], bool] | None = None,
                       timeout_s: float = 10.0) -> _M:
        """Await the next received message of `msg_type` satisfying `predicate`.

        Raises TimeoutError with a message naming what was awaited.
        """
        if self._loop is None:
            raise RuntimeError("actor not started")
        fut: asyncio.Future[_M] = self._loop.create_future()
        self._waiters.add(msg_type, predicate, fut)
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

    # ----------------------------------------------------------------- sending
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
        if sent and self._lsf is not None:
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

    def on_exception(self, loc: str, exc: Exception) -> None:
        logger.error("%s: uncaught %s in %s: %s", self.system_name, type(exc).__name__, loc, exc,
                     exc_info=exc)
