"""Sampling the ocean server from inside the actor's event loop without ever blocking it.

Points queue up while a request is in flight and go together in the next one. The server
stands in for the vehicle's sensor, and a point's value does not depend on when it is asked
for: when the server cannot be reached within ``timeout_s`` the points go back to the head of
the queue and are asked for again once it answers (the
:class:`~oceanserver.client.OceanClient` reconnects with backoff by itself), so a restarted
server loses nothing. Points are dropped (counted in ``missing``) beyond ``max_pending`` (the
oldest first), when the server answers a request with an error, and when the mission ends
with points still waiting for it (:meth:`OceanSampler.give_up`).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

import numpy as np

from auvsampler.model import SensorAnswer
from oceanserver.client import OceanClient, OceanServerError, OceanServerUnavailable

logger = logging.getLogger("auvsampler.actor")

class OceanSampler:
    """One request at a time to the ocean server, each point at its own depth; results go to
    ``on_values``."""

    def __init__(self, host: str, port: int,
                 time_of: Callable[[np.ndarray], np.ndarray], *,
                 on_values: SensorAnswer | None = None, timeout_s: float = 2.0,
                 max_pending: int = 2000, retry_s: float = 0.5,
                 on_state: Callable[[bool, str], None] | None = None) -> None:
        self.client = OceanClient(host, port, timeout_s=timeout_s,
                                  connect_timeout_s=min(1.0, timeout_s))
        self.time_of = time_of
        self.on_values = on_values
        self.on_state = on_state
        self.max_pending = int(max_pending)
        self.retry_s = float(retry_s)
        """Wall seconds between attempts while the server cannot be reached."""
        self._pending = np.empty((0, 4))
        """Rows of (mission time s, lat deg, lon deg, depth m) waiting for the next request."""
        self._wake = asyncio.Event()
        self._stopped = False
        self.available = True
        self.missing = 0
        """Points that got no value: dropped, refused, or still waiting at the end."""
        self.answered = 0
        """Points the server gave a value for (NaN included: outside its data)."""
        self.outside = 0
        """Points the server answered with no value (NaN: outside its data or on land)."""
        self._in_flight = 0

    def submit(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
               depth_m: np.ndarray) -> None:
        """Queue points (the oldest are dropped beyond ``max_pending``)."""
        times = np.asarray(times_s, float)
        rows = np.column_stack([times, np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                                np.broadcast_to(np.asarray(depth_m, float), times.shape)])
        self._queue(self._pending, rows)

    def _queue(self, first: np.ndarray, then: np.ndarray) -> None:
        self._pending = np.concatenate([first, then])
        overflow = len(self._pending) - self.max_pending
        if overflow > 0:
            self._pending = self._pending[overflow:]
            self.missing += overflow
        if len(self._pending):
            self._wake.set()

    def give_up(self) -> None:
        """The mission ends: the points still waiting for the server (queued or asked for) are
        missed, and counted so; then :meth:`stop`."""
        if not self._stopped:
            self.missing += len(self._pending) + self._in_flight
            self._in_flight = 0
        self.stop()

    def stop(self) -> None:
        """End :meth:`run` (also when a cancellation got lost: Python 3.11's wait_for, used by
        the client, can swallow one that coincides with an answer)."""
        self._stopped = True
        self._pending = np.empty((0, 4))
        self._wake.set()

    async def run(self) -> None:
        """Serve the queue until stopped or cancelled."""
        try:
            while not self._stopped:
                await self._wake.wait()
                self._wake.clear()
                batch, self._pending = self._pending, np.empty((0, 4))
                if len(batch) and not self._stopped:
                    await self._request(batch)
        finally:
            await self.client.close()

    async def _request(self, batch: np.ndarray) -> None:
        times, lat, lon, depth = batch[:, 0], batch[:, 1], batch[:, 2], batch[:, 3]
        points = np.column_stack([lat, lon, depth, self.time_of(times)])
        self._in_flight = len(batch)
        try:
            res = await self.client.sample(["temperature"], points)
        except (OceanServerError, ValueError) as exc:
            self._in_flight = 0
            if self._stopped:
                return
            self.missing += len(batch)
            logger.warning("ocean server refused %d points, they are missed: %s",
                           len(batch), exc)
            return
        except (OceanServerUnavailable, OSError) as exc:
            self._in_flight = 0
            if self._stopped:
                return
            self._queue(batch, self._pending)
            self._wake.set()
            if self.available:
                self.available = False
                logger.warning("ocean server unavailable, samples wait for it: %s", exc)
                if self.on_state is not None:
                    self.on_state(False, str(exc))
            await asyncio.sleep(self.retry_s)
            return
        self._in_flight = 0
        if self._stopped:
            return  # given up meanwhile: these points are counted missed
        if not self.available:
            self.available = True
            logger.warning("ocean server answers again")
            if self.on_state is not None:
                self.on_state(True, "")
        values = np.asarray(res.values["temperature"], float)
        self.answered += len(values)
        self.outside += int(np.count_nonzero(~np.isfinite(values)))
        if self.on_values is not None:
            self.on_values(times, lat, lon, depth, values)
