"""What the mission runner needs from the world around it.

A mission is driven by vehicles (they are sent waypoints and report positions, sample points
and arrivals back to the runner), read by a sensor, timed by a clock that the vehicle side
keeps, carried between vehicles by a carrier and written down by a recorder. The fast
simulator and the IMC actor each implement these once (:mod:`auvsampler.vehicles`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from auvsampler.agent import ClosedCell, Waypoint
from auvsampler.model import Observation, SensorAnswer


class Vehicle(Protocol):
    """A vehicle as the runner drives it."""

    def go_to(self, waypoint: Waypoint, time_s: float) -> None:
        """Drive to ``waypoint`` from now (a new one replaces the current one)."""
        ...

    def stop(self, time_s: float) -> None:
        """No more waypoints: end the plan and stay."""
        ...


class Sensor(Protocol):
    """Temperature at vehicle positions: the field in process or the ocean server."""

    def request(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                depth_m: np.ndarray, answer: SensorAnswer) -> None:
        """Ask for values at mission times, positions and depths (one per point); ``answer``
        is called once they are known (at once in process, later over the network, never for
        points it lost)."""
        ...


class Clock(Protocol):
    """Mission time as the vehicle side keeps it."""

    @property
    def now_s(self) -> float: ...

    def call_at(self, time_s: float, fn: Callable[[], None], advance: Sequence[str] = (),
                exact: bool = True) -> None:
        """Run ``fn`` at mission time ``time_s``. ``advance``: the vehicles whose reports must be
        up to that time first (a clock that moves the vehicles itself does it); ``exact=False``:
        up to the last cell each has left is enough."""
        ...


Carrier = Callable[[str, str, Any, float], None]
"""carrier(sender, receiver, message, delay_s): move one sharing message between vehicles."""


class Recorder(Protocol):
    """Where a vehicle's records go (the run folder, and the actor's durable log)."""

    def samples(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                values_c: np.ndarray, depth_m: np.ndarray | None = None,
                layers: np.ndarray | None = None, qc_flags: np.ndarray | None = None
                ) -> None: ...

    def own_cell(self, closed: ClosedCell) -> None: ...

    def peer_cells(self, observations: Sequence[Observation], received_s: float,
                   via: str | None = None) -> None: ...

    def decision(self, record: dict[str, Any]) -> None: ...

    def track(self, time_s: float, lat_deg: float, lon_deg: float, distance_m: float,
              jumped: bool = False, depth_m: float | None = None,
              east_north_m: tuple[float, float] | None = None) -> None: ...

    def waypoint(self, event: str, cell: tuple[int, int], time_s: float, **info: Any
                 ) -> None: ...

    def event(self, time_s: float | None, what: str, **info: Any) -> None: ...

    def given(self, kind: str, time_s: float, **info: Any) -> None: ...

    def metrics(self, row: dict[str, Any], snapshot: tuple[np.ndarray, np.ndarray] | None
                ) -> None: ...
