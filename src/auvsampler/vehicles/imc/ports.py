"""The IMC side's clock and sensor as the mission runner sees them.

The runner lives in the actor's worker thread; the IMC link in its event loop. These adapters
cross between the two: :class:`VehicleClock` keeps the runner's timed calls until the vehicle's
mission time reaches them (the actor's tick polls :meth:`VehicleClock.due`), and
:class:`OceanServerSensor` hands sample points to the ocean-server client on the loop and
passes the values back to whoever asked.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from auvsampler.model import SensorAnswer
from auvsampler.vehicles.imc.ocean import OceanSampler


class VehicleClock:
    """Mission time of the vehicle (``now`` reads it) and the runner's timed calls."""

    def __init__(self, now: Callable[[], float]) -> None:
        self._now = now
        self._lock = threading.Lock()
        self._calls: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = itertools.count()

    @property
    def now_s(self) -> float:
        return self._now()

    def call_at(self, time_s: float, fn: Callable[[], None], advance: Sequence[str] = (),
                exact: bool = True) -> None:
        """Keep ``fn`` until mission time ``time_s`` (thread-safe; ``advance`` and ``exact``
        are for clocks that move the vehicles themselves)."""
        with self._lock:
            heapq.heappush(self._calls, (float(time_s), next(self._seq), fn))

    def due(self) -> list[Callable[[], None]]:
        """The calls whose time has come, in time order (removed)."""
        now = self._now()
        out = []
        with self._lock:
            while self._calls and self._calls[0][0] <= now:
                out.append(heapq.heappop(self._calls)[2])
        return out


class OceanServerSensor:
    """Sample points to the ocean server at ``host:port`` (through its own
    :class:`OceanSampler`, :attr:`sampler`, built with the ``sampler_options``), values back
    through ``deliver(answer, times, lat, lon, depth, values)`` (the actor queues them for its
    worker)."""

    def __init__(self, host: str, port: int, time_of: Callable[[np.ndarray], np.ndarray],
                 loop: asyncio.AbstractEventLoop, deliver: Callable[..., None],
                 **sampler_options: Any) -> None:
        self.loop = loop
        self.deliver = deliver
        self._answer: SensorAnswer | None = None
        self.sampler = OceanSampler(host, port, time_of, on_values=self._on_values,
                                    **sampler_options)

    def request(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                depth_m: np.ndarray, answer: SensorAnswer) -> None:
        self._answer = answer
        self.loop.call_soon_threadsafe(self.sampler.submit, times_s, lat_deg, lon_deg,
                                       depth_m)

    def _on_values(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                   depth_m: np.ndarray, values_c: np.ndarray) -> None:
        if self._answer is not None and len(times_s):
            self.deliver(self._answer, times_s, lat_deg, lon_deg, depth_m, values_c)
