"""Mission time from the vehicle's clock, and when (and where) to take samples.

Mission time is vehicle time: seconds of the vehicle's EstimatedState stamps since the mission
began (a vehicle simulator running K times fast gives K mission seconds per wall second). A
vehicle whose clock jumps back (it rebooted) does not turn the mission back: time continues
from where it was. Samples are taken every ``interval_s`` of mission time at the vehicle's
position, interpolated between consecutive EstimatedStates (a vehicle simulator reports less
often than once a second when it runs fast), and at its depth, interpolated alike; across a gap
or a jump no positions are invented.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from auvsampler.imc import distance_m
from auvsampler.motion import jumped


class MissionClock:
    """Maps vehicle timestamps (POSIX s) to monotonic mission seconds."""

    def __init__(self, start_posix_s: float, floor_s: float = 0.0,
                 jump_back_tolerance_s: float = 1.0) -> None:
        if not math.isfinite(start_posix_s):
            raise ValueError(f"mission start must be a finite time, got {start_posix_s!r}")
        self.start_posix_s = float(start_posix_s)
        self.offset_s = 0.0
        self.floor_s = float(floor_s)
        self.tolerance_s = float(jump_back_tolerance_s)
        self._last_vehicle_s: float | None = None

    def mission_s(self, vehicle_s: float) -> float:
        """Mission time of a vehicle timestamp (never below the last one returned)."""
        raw = vehicle_s - self.start_posix_s + self.offset_s
        last = self._last_vehicle_s
        if last is not None and vehicle_s < last - self.tolerance_s:
            self.offset_s += self.floor_s - raw
            raw = self.floor_s
        elif raw < self.floor_s:
            if last is None:  # a resumed mission whose vehicle clock restarted meanwhile
                self.offset_s += self.floor_s - raw
            raw = self.floor_s
        self._last_vehicle_s = vehicle_s
        self.floor_s = raw
        return raw

    @property
    def now_s(self) -> float:
        """The latest mission time returned (or the floor it started from)."""
        return self.floor_s


@dataclass(frozen=True)
class SamplePoint:
    time_s: float
    lat_deg: float
    lon_deg: float
    depth_m: float = 0.0


class SampleTimer:
    """Sample times on the grid ``k * interval_s`` with positions between fixes."""

    def __init__(self, interval_s: float, *, max_gap_s: float = 30.0,
                 speed_m_s: float = 1.6, next_s: float | None = None) -> None:
        if not interval_s > 0:
            raise ValueError(f"sample interval must be > 0, got {interval_s}")
        self.interval_s = float(interval_s)
        self.max_gap_s = float(max_gap_s)
        self.speed_m_s = float(speed_m_s)
        self._next_s = next_s
        self._last: SamplePoint | None = None

    def _grid_after(self, t_s: float, inclusive: bool) -> float:
        k = math.ceil(t_s / self.interval_s - 1e-9) if inclusive else \
            math.floor(t_s / self.interval_s + 1e-9) + 1
        return k * self.interval_s

    def fix(self, time_s: float, lat_deg: float, lon_deg: float, depth_m: float = 0.0
            ) -> list[SamplePoint]:
        """A position fix at mission time ``time_s``; returns the samples now due."""
        here = SamplePoint(float(time_s), float(lat_deg), float(lon_deg), float(depth_m))
        prev, self._last = self._last, here
        if prev is None:
            if self._next_s is None or self._next_s < here.time_s - 1e-9:
                self._next_s = self._grid_after(here.time_s, inclusive=True)
            return self._take_at(here)
        assert self._next_s is not None
        if here.time_s <= prev.time_s:
            self._last = prev
            return []
        dt = here.time_s - prev.time_s
        jump = distance_m(prev.lat_deg, prev.lon_deg, here.lat_deg, here.lon_deg)
        if dt > self.max_gap_s or jumped(jump, dt, self.speed_m_s):
            self._next_s = max(self._next_s, self._grid_after(here.time_s, inclusive=True))
            return self._take_at(here)
        self._next_s = max(self._next_s, self._grid_after(prev.time_s, inclusive=False))
        out = []
        while self._next_s <= here.time_s + 1e-9:
            f = (self._next_s - prev.time_s) / dt
            out.append(SamplePoint(self._next_s,
                                   prev.lat_deg + f * (here.lat_deg - prev.lat_deg),
                                   prev.lon_deg + f * (here.lon_deg - prev.lon_deg),
                                   prev.depth_m + f * (here.depth_m - prev.depth_m)))
            self._next_s += self.interval_s
        return out

    def forget(self) -> None:
        """Take the next fix as a first one: nothing is interpolated from the last (the
        vehicle was silent in between, e.g. it rebooted)."""
        self._last = None

    def _take_at(self, here: SamplePoint) -> list[SamplePoint]:
        assert self._next_s is not None
        if abs(self._next_s - here.time_s) < 1e-6:
            self._next_s += self.interval_s
            return [here]
        return []
