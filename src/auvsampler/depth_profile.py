"""The depth a vehicle flies along a leg: hold a depth, or yo-yo between two.

Vertical motion is limited by the vehicle's pitch: it climbs or dives at most
``speed * sin(max_pitch)``. The speed is kept along the leg (horizontal speed is the vehicle's
speed whatever its depth does), so a depth change of ``dz`` takes ``dz / sin(max_pitch)``
metres of the leg. A leg toward a waypoint of another depth changes depth at that rate from
the start of the leg until it is there (or the leg ends); a yo-yo leg flies a triangular
profile between its shallow and deep depth, first toward the one farther from where it
starts, turning at each; with a dwell it flies that many metres level at the shallow depth at
each shallow turn (more samples of the layer users read first, at the cost of fewer
crossings of the others).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, overload

import numpy as np

DEFAULT_MAX_PITCH_DEG = 15.0
"""A LAUV's usual pitch limit while changing depth."""


def vertical_speed_m_s(speed_m_s: float, max_pitch_deg: float) -> float:
    """The fastest climb or dive of a vehicle at ``speed_m_s`` pitched ``max_pitch_deg``."""
    return float(speed_m_s) * math.sin(math.radians(max_pitch_deg))


@dataclass(frozen=True)
class DepthPlan:
    """How a leg is flown in depth: hold ``depth_m``, or a yo-yo ``yoyo_m`` (shallow, deep)
    ending at ``end_depth_m`` (where the next leg's plan starts; None: ``depth_m``), level
    for ``dwell_m`` metres at each of its shallow turns."""

    depth_m: float
    yoyo_m: tuple[float, float] | None = None
    end_depth_m: float | None = None
    dwell_m: float = 0.0

    def record(self) -> dict[str, Any]:
        """The plan as a log record's fields (``dwell_m`` only when there is a dwell)."""
        rec: dict[str, Any] = {"depth_m": self.depth_m,
                               "yoyo_m": None if self.yoyo_m is None else list(self.yoyo_m),
                               "end_depth_m": self.end_depth_m}
        if self.dwell_m > 0.0:
            rec["dwell_m"] = self.dwell_m
        return rec

    @classmethod
    def from_record(cls, rec: dict[str, Any]) -> DepthPlan | None:
        """The plan a log record holds (None: a record without one)."""
        if rec.get("depth_m") is None:
            return None
        yoyo = rec.get("yoyo_m")
        end = rec.get("end_depth_m")
        return cls(float(rec["depth_m"]),
                   None if yoyo is None else (float(yoyo[0]), float(yoyo[1])),
                   None if end is None else float(end), float(rec.get("dwell_m") or 0.0))


@dataclass(frozen=True)
class LegProfile:
    """Depth along a leg: piecewise linear through ``(distances_m[k], depths_m[k])``, the
    first at the leg's start (0) and the last at its end; beyond, the last depth holds."""

    distances_m: tuple[float, ...]
    depths_m: tuple[float, ...]

    @overload
    def depth_at(self, distance_m: float) -> float: ...

    @overload
    def depth_at(self, distance_m: np.ndarray) -> np.ndarray: ...

    def depth_at(self, distance_m: np.ndarray | float) -> np.ndarray | float:
        """Depth at distances along the leg (m): a float of one distance, an array of an array."""
        return np.interp(distance_m, self.distances_m, self.depths_m)

    @property
    def end_depth_m(self) -> float:
        return self.depths_m[-1]


def leg_profile(start_depth_m: float, depth_m: float, yoyo_m: tuple[float, float] | None,
                length_m: float, max_pitch_deg: float, lead_m: float = 0.0,
                dwell_m: float = 0.0) -> LegProfile:
    """The depths of a leg of ``length_m`` starting at ``start_depth_m``.

    ``yoyo_m`` None: toward ``depth_m`` and hold it. Otherwise (shallow, deep): turns at each
    of the two depths, flying ``dwell_m`` metres level at the shallow one after each shallow
    turn (a leg that starts there dives first). ``lead_m`` > 0 spaces the turn points so that
    a vehicle changing depth at its limit is at each turn depth that many metres before the
    point (a vehicle told to reach a point at a depth needs to be there when it is close to
    the point); the points returned are then where the turns are ordered, not the depths
    flown between them.
    """
    slope = math.sin(math.radians(max_pitch_deg))
    if not 0.0 < max_pitch_deg <= 90.0:
        raise ValueError(f"max_pitch_deg={max_pitch_deg} must be in (0, 90)")
    if not (math.isfinite(dwell_m) and dwell_m >= 0.0):
        raise ValueError(f"dwell_m={dwell_m} must be a distance >= 0 m")
    length_m = max(float(length_m), 0.0)
    d = float(start_depth_m)
    xs, ds = [0.0], [d]
    if yoyo_m is None or length_m == 0.0:
        return _toward(xs, ds, d, float(depth_m), length_m, slope)
    shallow, deep = (float(z) for z in yoyo_m)
    if not (0.0 <= shallow <= deep and math.isfinite(deep)):
        raise ValueError(f"yoyo_m={yoyo_m} must be (shallow, deep) depths, 0 <= shallow <= deep")
    if deep - shallow < 1e-6:
        return _toward(xs, ds, d, shallow, length_m, slope)
    target = deep if abs(deep - d) >= abs(d - shallow) else shallow
    x = 0.0
    while True:
        need = abs(target - d) / slope
        if x + need + lead_m >= length_m:
            step = max(length_m - x - lead_m, 0.0)
            d_end = d + math.copysign(min(abs(target - d), step * slope), target - d)
            xs.append(length_m)
            ds.append(d_end)
            return LegProfile(tuple(xs), tuple(ds))
        x += need + lead_m
        d = target
        xs.append(x)
        ds.append(d)
        if target == shallow and dwell_m > 0.0:
            x += dwell_m
            if x >= length_m:
                xs.append(length_m)
                ds.append(d)
                return LegProfile(tuple(xs), tuple(ds))
            xs.append(x)
            ds.append(d)
        target = shallow if target == deep else deep


def _toward(xs: list[float], ds: list[float], d: float, goal: float, length_m: float,
            slope: float) -> LegProfile:
    need = abs(goal - d) / slope
    if need > 0.0:
        run = min(need, length_m)
        xs.append(run)
        ds.append(d + math.copysign(run * slope, goal - d) if run < need else goal)
    if xs[-1] < length_m:
        xs.append(length_m)
        ds.append(ds[-1])
    return LegProfile(tuple(xs), tuple(ds))
