"""Simulated clock and a simple kinematic vehicle for the built-in IMC vehicle.

The vehicle moves in a local north/east/down frame around a WGS-84 origin, as DUNE's
navigation reports it (EstimatedState lat/lon = origin, x/y/z = offsets). Motion is
straight-line at the commanded speed, circles for loitering, and a pitch-limited vertical
rate: a vehicle moving at speed v climbs or dives at most v * sin(max_pitch) (DUNE's LAUV depth
controller: 'Maximum Pitch Reference' 15 deg), keeping its horizontal speed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from imcpy.coordinates import WGS84

from auvsampler.depth_profile import vertical_speed_m_s


class AcceleratedClock:
    """Epoch seconds running `speed_factor` times faster than the wall clock.

    It starts at ``start_s`` (default: now). With ``anchor_s`` instead, it reads ``anchor_s`` at
    POSIX wall time ``anchor_s`` and has run K times fast since: clocks given the same anchor
    agree, and one started again later carries on where the first would be.
    """

    def __init__(self, speed_factor: float = 1.0, start_s: float | None = None,
                 anchor_s: float | None = None):
        if not (math.isfinite(speed_factor) and speed_factor > 0):
            raise ValueError(f"speed factor must be > 0, got {speed_factor!r}")
        if start_s is not None and anchor_s is not None:
            raise ValueError("give a clock a start or an anchor, not both")
        self.speed_factor = float(speed_factor)
        wall = time.time()
        if anchor_s is not None:
            if not (math.isfinite(anchor_s) and anchor_s <= wall):
                raise ValueError(f"clock anchor {anchor_s!r} is not a past POSIX time")
            start_s = anchor_s + self.speed_factor * (wall - anchor_s)
        self._epoch0 = wall if start_s is None else float(start_s)
        self._mono0 = time.monotonic()

    def now(self) -> float:
        return self._epoch0 + self.speed_factor * (time.monotonic() - self._mono0)

    def wall_to_sim(self, wall_s: float) -> float:
        """A wall-clock duration in simulated seconds."""
        return wall_s * self.speed_factor


@dataclass
class MotionCommand:
    """What the vehicle is asked to do.

    mode: "idle" (no thrust: stop and float up), "goto" (straight to the target at
    `speed_m_s`), "loiter" (circle the target at `radius_m`).
    """

    mode: str = "idle"
    lat_rad: float = 0.0
    lon_rad: float = 0.0
    depth_m: float = 0.0
    speed_m_s: float = 0.0
    radius_m: float = 0.0
    clockwise: bool = True


@dataclass
class VehicleLimits:
    max_speed_m_s: float = 2.0
    max_pitch_deg: float = 15.0
    """Pitch limit while changing depth: vertical rate <= speed * sin(max_pitch_deg)."""
    vertical_speed_m_s: float = math.inf
    """A further cap on the dive/climb rate (none by default)."""
    surface_rate_m_s: float = 0.2
    """Rise rate when idle (positively buoyant)."""
    max_depth_m: float = 100.0
    """DUNE's lauv-simulator-1 'Absolute Maximum Depth'."""

    def __post_init__(self) -> None:
        if not 0.0 < self.max_pitch_deg <= 90.0:
            raise ValueError(f"max pitch must be in (0, 90] degrees, got {self.max_pitch_deg!r}")


class Kinematics:
    """Position, heading, speed and depth of the simulated vehicle."""

    def __init__(self, lat_deg: float, lon_deg: float, limits: VehicleLimits | None = None):
        self.limits = limits or VehicleLimits()
        self.origin_lat_rad = 0.0
        self.origin_lon_rad = 0.0
        self.origin_height_m = 0.0
        self.north_m = 0.0
        self.east_m = 0.0
        self.depth_m = 0.0
        self.heading_rad = 0.0
        self.speed_m_s = 0.0
        self.vn_m_s = 0.0
        self.ve_m_s = 0.0
        self.vd_m_s = 0.0
        self.command = MotionCommand()
        self.reset_origin(math.radians(lat_deg), math.radians(lon_deg), 0.0)

    def reset_origin(self, lat_rad: float, lon_rad: float, height_m: float) -> None:
        """Jump to a new position (a MANUAL_INPUT GpsFix): at the surface, offsets zero."""
        self.origin_lat_rad = float(lat_rad)
        self.origin_lon_rad = float(lon_rad)
        self.origin_height_m = float(height_m)
        self.north_m = self.east_m = self.depth_m = 0.0
        self.vn_m_s = self.ve_m_s = self.vd_m_s = 0.0

    def absolute_lat_lon_rad(self) -> tuple[float, float]:
        return WGS84.displace(self.origin_lat_rad, self.origin_lon_rad, self.north_m, self.east_m)

    def offset_of(self, lat_rad: float, lon_rad: float) -> tuple[float, float]:
        """North/east offset (m) of a point from the origin."""
        n, e, _ = WGS84.displacement(self.origin_lat_rad, self.origin_lon_rad, 0.0,
                                     lat_rad, lon_rad, 0.0)
        return n, e

    def horizontal_distance_to(self, lat_rad: float, lon_rad: float) -> float:
        n, e = self.offset_of(lat_rad, lon_rad)
        return math.hypot(n - self.north_m, e - self.east_m)

    def step(self, dt_s: float, max_substep_s: float = 1.0) -> None:
        """Advance by dt_s simulated seconds (split into sub-steps for smooth circles)."""
        if dt_s <= 0:
            return
        n_steps = max(1, math.ceil(dt_s / max_substep_s))
        h = dt_s / n_steps
        cmd = self.command
        target = self.offset_of(cmd.lat_rad, cmd.lon_rad) if cmd.mode != "idle" else None
        n0, e0, d0 = self.north_m, self.east_m, self.depth_m
        for _ in range(n_steps):
            self._substep(h, cmd, target)
        self.vn_m_s = (self.north_m - n0) / dt_s
        self.ve_m_s = (self.east_m - e0) / dt_s
        self.vd_m_s = (self.depth_m - d0) / dt_s
        self.speed_m_s = math.hypot(self.vn_m_s, self.ve_m_s)

    def _substep(self, h: float, cmd: MotionCommand, target: tuple[float, float] | None) -> None:
        lim = self.limits
        speed = min(max(cmd.speed_m_s, 0.0), lim.max_speed_m_s)
        if cmd.mode == "goto" and target is not None:
            self._move_towards(target, speed * h)
        elif cmd.mode == "loiter" and target is not None:
            self._loiter(target, cmd.radius_m, cmd.clockwise, speed * h)
        # vertical: a stopped (or idle) vehicle floats up; a moving one dives/climbs
        if cmd.mode == "idle" or speed <= 0:
            goal, rate = 0.0, lim.surface_rate_m_s
        else:
            goal = min(max(cmd.depth_m, 0.0), lim.max_depth_m)
            rate = min(lim.vertical_speed_m_s,
                       vertical_speed_m_s(speed, lim.max_pitch_deg))
        dz = goal - self.depth_m
        self.depth_m += math.copysign(min(abs(dz), rate * h), dz)

    def _move_towards(self, target: tuple[float, float], step_m: float) -> None:
        dn, de = target[0] - self.north_m, target[1] - self.east_m
        dist = math.hypot(dn, de)
        if dist <= 1e-9 or step_m <= 0:
            return
        self.heading_rad = math.atan2(de, dn)
        frac = min(1.0, step_m / dist)
        self.north_m += dn * frac
        self.east_m += de * frac

    def _loiter(self, center: tuple[float, float], radius_m: float, clockwise: bool,
                step_m: float) -> None:
        if step_m <= 0:
            return
        radius = max(radius_m, 1.0)
        rn, re = self.north_m - center[0], self.east_m - center[1]
        r = math.hypot(rn, re)
        if abs(r - radius) > 0.5 * radius or r < 1e-6:
            # reach the circle first: head for its nearest point
            if r < 1e-6:
                rn, re, r = radius, 0.0, radius
                goal = (center[0] + rn, center[1] + re)
            else:
                goal = (center[0] + rn / r * radius, center[1] + re / r * radius)
            self._move_towards(goal, step_m)
            return
        theta = math.atan2(re, rn)
        dtheta = step_m / radius * (1.0 if clockwise else -1.0)
        goal = (center[0] + radius * math.cos(theta + dtheta),
                center[1] + radius * math.sin(theta + dtheta))
        self._move_towards(goal, step_m)
