"""Asyncio client of the ocean server (JSON-lines protocol) with timeouts and reconnection.

>>> async with OceanClient("127.0.0.1", 28813) as ocean:          # doctest: +SKIP
...     t_c = await ocean.temperature_c(63.47, 7.52, 0.5, 1452735000.0)

Every call has a deadline (``timeout_s``). Within it the client connects (each attempt bounded
by ``connect_timeout_s``), sends, and waits for the answer; when the connection fails or drops it
reconnects with exponential backoff (``backoff_initial_s`` doubling up to ``backoff_max_s``) and
sends again (reads are idempotent). When no answer arrives by the deadline it raises
:class:`OceanServerUnavailable`. An error answered by the server (unknown variable, bad point)
raises :class:`OceanServerError` and is not retried.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from oceanserver.field import FieldSample

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 28813
BATCH_POINTS = 10_000
_READ_LIMIT = 64 * 1024 * 1024


class OceanServerUnavailable(ConnectionError):  # noqa: N818 (name used across the package)
    """No answer from the ocean server within the deadline."""


class OceanServerError(RuntimeError):
    """The server answered with an error (``code`` as in the JSON protocol)."""

    def __init__(self, code: str, message: str):
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


def _points_arrays(points: Any) -> tuple[np.ndarray, ...]:
    """(lat, lon, depth, time) arrays from tuples, an (n, 4) array or a mapping of columns."""
    if isinstance(points, Mapping):
        cols = [np.atleast_1d(np.asarray(points[k], float)) for k in ("lat", "lon", "depth",
                                                                       "time")]
        return tuple(np.broadcast_arrays(*cols))
    arr = np.asarray(points, float)
    if arr.ndim == 1 and arr.size == 4:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"points must be (lat, lon, depth, time_posix_s) rows, got shape "
                         f"{arr.shape}")
    return arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3]


class OceanClient:
    """A connection to the ocean server; one request at a time (use several for parallelism)."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 timeout_s: float = 10.0, connect_timeout_s: float = 2.0,
                 backoff_initial_s: float = 0.05, backoff_max_s: float = 1.0) -> None:
        if not (timeout_s > 0 and connect_timeout_s > 0 and backoff_initial_s > 0
                and backoff_max_s >= backoff_initial_s):
            raise ValueError("timeouts and backoff must be positive (backoff_max >= initial)")
        self.host = host
        self.port = port
        self.timeout_s = timeout_s
        self.connect_timeout_s = connect_timeout_s
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None
        self._lock: asyncio.Lock | None = None
        self._ids = itertools.count(1)
        self.reconnects = 0

    # -- connection ------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._writer is not None and not self._writer.is_closing()

    async def connect(self) -> None:
        """Connect now (otherwise the first request connects); raises OceanServerUnavailable."""
        deadline = time.monotonic() + self.timeout_s
        async with self._get_lock():
            await self._ensure_connected(deadline)

    def _get_lock(self) -> asyncio.Lock:
        if self._lock is None:
            self._lock = asyncio.Lock()
        return self._lock

    async def _ensure_connected(self, deadline: float) -> None:
        delay = self.backoff_initial_s
        last: Exception | None = None
        while not self.connected:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise OceanServerUnavailable(
                    f"ocean server {self.host}:{self.port} unreachable: {last}")
            try:
                self._reader, self._writer = await asyncio.wait_for(
                    asyncio.open_connection(self.host, self.port, limit=_READ_LIMIT),
                    min(self.connect_timeout_s, remaining))
                return
            except (OSError, TimeoutError) as exc:
                last = exc
            await asyncio.sleep(max(0.0, min(delay, deadline - time.monotonic())))
            delay = min(delay * 2.0, self.backoff_max_s)

    async def _drop(self) -> None:
        writer, self._reader, self._writer = self._writer, None, None
        if writer is not None:
            writer.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(writer.wait_closed(), 1.0)

    async def close(self) -> None:
        """Close the connection (a later request reconnects)."""
        await self._drop()

    async def __aenter__(self) -> OceanClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # -- requests --------------------------------------------------------------------------
    async def request(self, obj: dict, timeout_s: float | None = None) -> dict:
        """Send one JSON request and return the decoded answer (``id`` is set here)."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        rid = next(self._ids)
        line = (json.dumps({**obj, "id": rid}, allow_nan=False) + "\n").encode()
        delay = self.backoff_initial_s
        last: Exception | None = None
        async with self._get_lock():
            while True:
                await self._ensure_connected(deadline)
                assert self._reader is not None and self._writer is not None
                try:
                    self._writer.write(line)
                    await self._writer.drain()
                    raw = await asyncio.wait_for(self._reader.readline(),
                                                 max(deadline - time.monotonic(), 1e-3))
                    if not raw.endswith(b"\n"):
                        raise ConnectionResetError("connection closed by the server")
                    reply = json.loads(raw)
                    if reply.get("id") != rid:
                        raise ConnectionResetError(f"answer to request {reply.get('id')} while "
                                                   f"waiting for {rid}")
                    break
                except TimeoutError:
                    await self._drop()
                    raise OceanServerUnavailable(
                        f"no answer from ocean server {self.host}:{self.port} in time") from None
                except (OSError, ValueError, asyncio.IncompleteReadError) as exc:
                    last = exc
                    await self._drop()
                    self.reconnects += 1
                if time.monotonic() >= deadline:
                    raise OceanServerUnavailable(
                        f"ocean server {self.host}:{self.port} keeps failing: {last}")
                await asyncio.sleep(max(0.0, min(delay, deadline - time.monotonic())))
                delay = min(delay * 2.0, self.backoff_max_s)
        if "error" in reply:
            err = reply["error"] or {}
            raise OceanServerError(str(err.get("code")), str(err.get("message")))
        return reply

    async def listvar(self) -> list[str]:
        """Names of the variables the server has."""
        return list((await self.request({"op": "listvar"}))["vars"])

    async def info(self) -> dict:
        """Variables, units, time axis (ISO and POSIX s) and domain centre of the field."""
        return await self.request({"op": "info"})

    async def sample(self, variables: Sequence[str], points: Any,
                     timeout_s: float | None = None) -> FieldSample:
        """Values at points: rows of (lat_deg, lon_deg, depth_m, time_posix_s), an (n, 4)
        array, or a mapping with columns ``lat``, ``lon``, ``depth``, ``time``."""
        if isinstance(variables, str):
            variables = [variables]
        names = list(variables)
        lat, lon, depth, tim = _points_arrays(points)
        n = lat.size
        for key, col in (("lat", lat), ("lon", lon), ("depth", depth), ("time", tim)):
            bad = ~np.isfinite(col)
            if bad.any():
                raise ValueError(f"point {int(np.argmax(bad))}: {key} is not finite")
        values = {v: np.full(n, np.nan) for v in names}
        status = np.full(n, None, dtype=object)
        clamped = np.zeros(n, bool)
        for start in range(0, n, BATCH_POINTS):
            sl = slice(start, min(start + BATCH_POINTS, n))
            pts = [{"lat": a, "lon": b, "depth": c, "time": t} for a, b, c, t in zip(
                lat[sl].tolist(), lon[sl].tolist(), depth[sl].tolist(), tim[sl].tolist(),
                strict=True)]
            reply = await self.request({"vars": names, "points": pts}, timeout_s)
            for v in names:
                col = reply["values"][v]
                values[v][sl] = np.array([np.nan if x is None else x for x in col], float)
            status[sl] = reply["status"]
            clamped[sl] = reply.get("time_clamped", [False] * len(pts))
        return FieldSample(values, status, clamped)

    async def temperature_c(self, lat_deg: float, lon_deg: float, depth_m: float,
                            time_posix_s: float) -> float | None:
        """Temperature in degrees Celsius at one point, or None where the model has none."""
        res = await self.sample(["temperature"], [(lat_deg, lon_deg, depth_m, time_posix_s)])
        v = float(res.values["temperature"][0])
        return None if math.isnan(v) else v
