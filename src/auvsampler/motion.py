"""A vehicle's position fix, and the one test of whether a vehicle jumped between two fixes
(it was placed or rebooted) instead of driving there.

Whether a simulated vehicle that was not driven for a while must be placed back is another
question, with no time between the fixes to go by:
:data:`auvsampler.vehicles.imc.vehicle.PLACE_BACK_DISTANCE_M`."""

from __future__ import annotations

import math
from dataclasses import dataclass

JUMP_SPEED_FACTOR = 3.0
"""A move longer than this many times what the vehicle covers at its speed ..."""
JUMP_SLACK_M = 50.0
"""... plus this (GPS noise, a fix's lag) is a jump."""


@dataclass(frozen=True)
class Position:
    """Where a vehicle was at ``time_s``; what IMC's EstimatedState adds (height above the
    ellipsoid, heading, speed over ground) is NaN when the fix did not say."""

    lat_deg: float
    lon_deg: float
    depth_m: float
    time_s: float
    """The fix's time: mission seconds, or the vehicle clock's POSIX seconds over IMC."""
    height_m: float = math.nan
    heading_deg: float = math.nan
    speed_m_s: float = math.nan


def jumped(moved_m: float, elapsed_s: float, speed_m_s: float) -> bool:
    """Whether a vehicle of ``speed_m_s`` that moved ``moved_m`` in ``elapsed_s`` jumped: farther
    than ``JUMP_SPEED_FACTOR`` times what it covers at that speed (1 m/s at least) plus
    ``JUMP_SLACK_M``."""
    return moved_m > JUMP_SPEED_FACTOR * elapsed_s * max(speed_m_s, 1.0) + JUMP_SLACK_M
