"""Sampling the ocean server from inside the actor's event loop without ever blocking it.

Points queue up while a request is in flight and go together in the next one. When the server
does not answer within ``timeout_s`` the points of that request are dropped (a sample missed is
just missing, as with a sensor that hiccups) and the next request tries again: the
:class:`~oceanserver.client.OceanClient` reconnects with backoff by itself.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Sequence

import numpy as np

from auvsampler.vehicles.imc.timing import SamplePoint
from oceanserver.client import OceanClient, OceanServerError, OceanServerUnavailable

logger = logging.getLogger("auvsampler.actor")

SampleHandler = Callable[[Sequence[SamplePoint], np.ndarray], None]
"""Called on the loop with the points and their values in degrees C (NaN: no value there)."""


class OceanSampler:
    """One request at a time to the ocean server; results go to ``on_values``."""

    def __init__(self, host: str, port: int, depth_m: float,
                 time_of: Callable[[np.ndarray], np.ndarray], on_values: SampleHandler, *,
                 timeout_s: float = 2.0, max_pending: int = 2000,
                 on_state: Callable[[bool, str], None] | None = None) -> None:
        self.client = OceanClient(host, port, timeout_s=timeout_s,
                                  connect_timeout_s=min(1.0, timeout_s))
        self.depth_m = float(depth_m)
        self.time_of = time_of
        self.on_values = on_values
        self.on_state = on_state
        self.max_pending = int(max_pending)
        self._pending: list[SamplePoint] = []
        self._wake = asyncio.Event()
        self._stopped = False
        self.available = True
        self.requested = 0
        self.answered = 0
        self.missing = 0

    def submit(self, points: Sequence[SamplePoint]) -> None:
        """Queue points (the oldest are dropped beyond ``max_pending``)."""
        self._pending.extend(points)
        overflow = len(self._pending) - self.max_pending
        if overflow > 0:
            del self._pending[:overflow]
            self.missing += overflow
        if self._pending:
            self._wake.set()

    def stop(self) -> None:
        """End :meth:`run` (also when a cancellation got lost: Python 3.11's wait_for, used by
        the client, can swallow one that coincides with an answer)."""
        self._stopped = True
        self._pending = []
        self._wake.set()

    async def run(self) -> None:
        """Serve the queue until stopped or cancelled."""
        try:
            while not self._stopped:
                await self._wake.wait()
                self._wake.clear()
                batch, self._pending = self._pending, []
                if batch and not self._stopped:
                    await self._request(batch)
        finally:
            await self.client.close()

    async def _request(self, batch: list[SamplePoint]) -> None:
        times = np.array([p.time_s for p in batch], float)
        points = np.column_stack([
            [p.lat_deg for p in batch], [p.lon_deg for p in batch],
            np.full(len(batch), self.depth_m), self.time_of(times)])
        self.requested += len(batch)
        try:
            res = await self.client.sample(["temperature"], points)
        except (OceanServerUnavailable, OceanServerError, OSError, ValueError) as exc:
            self.missing += len(batch)
            if self.available:
                self.available = False
                logger.warning("ocean server unavailable, samples are missed: %s", exc)
                if self.on_state is not None:
                    self.on_state(False, str(exc))
            return
        if not self.available:
            self.available = True
            logger.warning("ocean server answers again")
            if self.on_state is not None:
                self.on_state(True, "")
        values = np.asarray(res.values["temperature"], float)
        self.answered += int(np.isfinite(values).sum())
        self.on_values(batch, values)
