"""Asyncio TCP ocean server: answers line and JSON-lines requests from an ocean field.

One request per line, one reply line per request, in order, on each connection; any number
of connections at once. Lines longer than ``max_line_bytes`` are answered with an error and
skipped up to the next newline. A short text request that arrives without a newline (clients of
the seed lineage send one unframed message and wait) is answered after ``unframed_wait_s`` of
silence. Large requests are interpolated in a worker thread so the event loop stays responsive.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import errno
import logging
import math
import os
import signal
import sys
import threading
from typing import Any

from oceanserver.displaced import displaced
from oceanserver.field import FieldFormatError, OceanField
from oceanserver.protocol import handle_line, is_json_line, json_error, text_error
from oceanserver.readers import ACCEPTED, open_field
from oceanserver.stencils import INTERPOLATIONS

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 28813
DEFAULT_MAX_LINE_BYTES = 4 * 1024 * 1024
OFFLOAD_BYTES = 32 * 1024
UNFRAMED_MAX_BYTES = 1024
_READ_CHUNK = 256 * 1024


def _default_data_file() -> str:
    from auvsampler import default_data_file

    return str(default_data_file())


class ServerSetupError(Exception):
    """The server cannot start: one line for the user and the exit status (2: bad option or
    data file, 1: the address cannot be used)."""

    def __init__(self, message: str, exit_status: int) -> None:
        super().__init__(message)
        self.exit_status = exit_status


class OceanServer:
    """TCP server over one :class:`OceanField`; use ``await start()`` then ``await close()``."""

    def __init__(self, field: OceanField, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 *, max_line_bytes: int = DEFAULT_MAX_LINE_BYTES,
                 unframed_wait_s: float = 0.25) -> None:
        if max_line_bytes < 64:
            raise ValueError(f"max_line_bytes={max_line_bytes} is too small")
        self.field = field
        self.host = host
        self.port = port
        self.max_line_bytes = max_line_bytes
        self.unframed_wait_s = unframed_wait_s
        self._server: asyncio.Server | None = None
        self._tasks: set[asyncio.Task] = set()

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) actually listened on (the real port when started with port 0)."""
        if self._server is None or not self._server.sockets:
            raise RuntimeError("the server is not started")
        host, port = self._server.sockets[0].getsockname()[:2]
        return host, port

    async def start(self) -> tuple[str, int]:
        """Bind and listen; raises OSError (e.g. EADDRINUSE) when the address cannot be used."""
        self._server = await asyncio.start_server(
            self._on_client, self.host, self.port, limit=_READ_CHUNK, reuse_address=True)
        return self.address

    async def serve_forever(self) -> None:
        if self._server is None:
            await self.start()
        assert self._server is not None
        await self._server.serve_forever()

    async def close(self) -> None:
        """Stop listening and drop every connection."""
        if self._server is not None:
            self._server.close()
        for task in list(self._tasks):
            task.cancel()
        if self._tasks:
            await asyncio.gather(*self._tasks, return_exceptions=True)
        if self._server is not None:
            with contextlib.suppress(Exception):
                await self._server.wait_closed()

    # -- connections -----------------------------------------------------------------------
    async def _on_client(self, reader: asyncio.StreamReader,
                         writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        if task is not None:
            self._tasks.add(task)
        peer = writer.get_extra_info("peername")
        log.debug("client %s connected", peer)
        try:
            await self._serve_connection(reader, writer)
        except (ConnectionError, asyncio.IncompleteReadError, TimeoutError, OSError) as exc:
            log.debug("client %s went away: %s", peer, exc)
        except asyncio.CancelledError:
            pass
        except Exception:  # a bug must not take the server down
            log.exception("connection %s failed", peer)
        finally:
            if task is not None:
                self._tasks.discard(task)
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()
            log.debug("client %s disconnected", peer)

    async def _answer(self, line: bytes) -> bytes:
        if line.endswith(b"\r"):
            line = line[:-1]
        if len(line) > OFFLOAD_BYTES:
            loop = asyncio.get_running_loop()
            return await loop.run_in_executor(None, handle_line, self.field, line)
        return handle_line(self.field, line)

    def _too_long(self, head: bytes) -> bytes:
        msg = f"request line longer than {self.max_line_bytes} bytes; skipped to the next newline"
        return json_error(None, "line_too_long", msg) if is_json_line(head) else text_error(msg)

    async def _serve_connection(self, reader: asyncio.StreamReader,
                                writer: asyncio.StreamWriter) -> None:
        buf = bytearray()
        discarding = False
        while True:
            if buf and not discarding and len(buf) <= UNFRAMED_MAX_BYTES and not is_json_line(buf):
                try:
                    chunk = await asyncio.wait_for(reader.read(_READ_CHUNK), self.unframed_wait_s)
                except TimeoutError:
                    # an unframed request (no newline): answer it as it is
                    line = bytes(buf)
                    buf.clear()
                    if line.strip():
                        writer.write(await self._answer(line))
                        await writer.drain()
                    continue
            else:
                chunk = await reader.read(_READ_CHUNK)
            if not chunk:
                return
            start = 0
            while True:
                nl = chunk.find(b"\n", start)
                if nl < 0:
                    if not discarding:
                        buf += chunk[start:]
                        if len(buf) > self.max_line_bytes:
                            writer.write(self._too_long(bytes(buf[:64])))
                            await writer.drain()
                            buf.clear()
                            discarding = True
                    break
                piece = chunk[start:nl]
                start = nl + 1
                if discarding:
                    discarding = False
                    continue
                if buf:
                    buf += piece
                    line = bytes(buf)
                    buf.clear()
                else:
                    line = piece
                if len(line) > self.max_line_bytes:
                    writer.write(self._too_long(line[:64]))
                else:  # a blank line gets its error reply too: one reply per line
                    writer.write(await self._answer(line))
                await writer.drain()


class ServerThread:
    """An :class:`OceanServer` on its own event loop in a daemon thread (tests, simulators).

    >>> with ServerThread(field, port=0) as srv:   # doctest: +SKIP
    ...     host, port = srv.address
    """

    def __init__(self, field: OceanField, host: str = DEFAULT_HOST, port: int = 0,
                 **kwargs: Any) -> None:
        self._server = OceanServer(field, host, port, **kwargs)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="oceanserver",
                                        daemon=True)
        self.address: tuple[str, int] | None = None

    def start(self) -> tuple[str, int]:
        self._thread.start()
        fut = asyncio.run_coroutine_threadsafe(self._server.start(), self._loop)
        try:
            self.address = fut.result(timeout=10)
        except BaseException:
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=5)
            raise
        return self.address

    def stop(self) -> None:
        if not self._thread.is_alive():
            return
        fut = asyncio.run_coroutine_threadsafe(self._server.close(), self._loop)
        with contextlib.suppress(Exception):
            fut.result(timeout=10)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=10)
        self._loop.close()

    def __enter__(self) -> ServerThread:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------
def add_server_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``auvsampler oceanserver`` and ``python -m oceanserver``."""
    parser.add_argument("--data", metavar="FILE", default=None,
                        help=f"{ACCEPTED} (default: the embedded field)")
    parser.add_argument("--host", default=DEFAULT_HOST,
                        help=f"address to listen on (default {DEFAULT_HOST}, loopback only)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help=f"TCP port (default {DEFAULT_PORT}; 0 = any free port, printed)")
    parser.add_argument("--max-line-bytes", type=int, default=DEFAULT_MAX_LINE_BYTES,
                        help="longest request line accepted (default 4 MiB)")
    parser.add_argument("--displace-m", nargs=2, type=float, metavar=("EAST", "NORTH"),
                        default=None,
                        help="serve the file's water moved this many metres east and north (a "
                        "forecast-error experiment: a mission's [truth] displace_m)")
    parser.add_argument("--interpolation", choices=INTERPOLATIONS, default="linear",
                        help="between the file's grid nodes: bilinear (default) or cubic (a "
                        "mission's [data] interpolation)")
    parser.add_argument("-v", "--verbose", action="store_true", help="log every connection")


async def _serve(server: OceanServer) -> None:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    try:
        await stop.wait()
    finally:
        await server.close()


def run_server(args: argparse.Namespace) -> int:
    """Open the field, listen, serve until SIGINT/SIGTERM; returns the exit code.

    Raises :class:`ServerSetupError` when an option or the data file is unusable, or the
    address cannot be listened on.
    """
    if not 0 <= args.port <= 65535:
        raise ServerSetupError(f"--port {args.port}: expected a TCP port 0..65535", 2)
    if args.max_line_bytes < 64:
        raise ServerSetupError(f"--max-line-bytes {args.max_line_bytes}: expected at least 64",
                               2)
    data = args.data or _default_data_file()
    east_m, north_m = getattr(args, "displace_m", None) or (0.0, 0.0)
    if not (math.isfinite(east_m) and math.isfinite(north_m)):
        raise ServerSetupError(f"--displace-m {east_m:g} {north_m:g}: expected finite metres", 2)
    kind = getattr(args, "interpolation", "linear")
    try:
        field = displaced(open_field(data, kind), east_m, north_m)
    except FieldFormatError as exc:
        raise ServerSetupError(f"--data: {exc}", 2) from None
    server = OceanServer(field, args.host, args.port, max_line_bytes=args.max_line_bytes)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s oceanserver %(levelname)s: %(message)s",
                        stream=sys.stderr)

    async def main() -> int:
        try:
            host, port = await server.start()
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise ServerSetupError(
                    f"port {args.port} on {args.host} is already in use (another ocean "
                    "server?); choose another with --port, or --port 0 for any free port",
                    1) from None
            raise ServerSetupError(
                f"cannot listen on {args.host}:{args.port}: {exc.strerror or exc}", 1) from None
        lat, lon = field.centre_latlon_deg()
        log.info("pid %d; data %s: %s; %d steps; centre %.4f N %.4f E%s%s", os.getpid(),
                 field.path, ",".join(field.variables), field.time_posix_s.size, lat, lon,
                 f"; water moved {east_m:g} m east, {north_m:g} m north"
                 if (east_m or north_m) else "",
                 f"; {kind} interpolation" if kind != "linear" else "")
        print(f"ocean server listening on {host}:{port}", file=sys.stderr, flush=True)
        await _serve(server)
        return 0

    try:
        return asyncio.run(main())
    except KeyboardInterrupt:
        return 130
