"""Builders and readers for the IMC messages a vehicle link uses.

Pure functions over imcpy message objects: no sockets, no event loop. Angles in the public
signatures are degrees (`_deg`); the messages carry radians, as IMC prescribes.
"""

from __future__ import annotations

import math
import time
import zlib

import imcpy
from imcpy.coordinates import WGS84, toWGS84

from auvsampler.motion import Position

BROADCAST_ID = 0xFFFF
"""IMC address meaning "any system"."""
ANY_ENTITY = 0xFF
"""IMC entity id meaning "any entity"."""
IMCPY_DEFAULT_ID = 0x3334
"""The id every stock imcpy actor uses; never derived, so actors do not collide on it."""

CCU_ID_RANGE = (0x4000, 0x7FFF)
"""IMC addresses for consoles/CCUs (DUNE's address table puts CCUs at 0x4xxx)."""
VEHICLE_ID_RANGE = (0x0800, 0x0FFF)
"""Addresses derived for simulated vehicles whose name is not in `KNOWN_VEHICLE_IDS`."""
KNOWN_VEHICLE_IDS = {"lauv-simulator-1": 0x00D1}
"""IMC ids DUNE's address table gives to vehicles the simulator can stand in for."""

FOLLOW_REFERENCE_MANEUVER_ID = "FollowReferenceManeuver"

_PROX = imcpy.FollowRefState.ProximityBits
_FRS = imcpy.FollowRefState.StateEnum
_REF = imcpy.Reference.FlagsBits


def derive_imc_id(name: str, id_range: tuple[int, int] = CCU_ID_RANGE) -> int:
    """A stable IMC id for a system name: CRC-32 of the name folded into `id_range` (inclusive).

    The same name always gives the same id, so restarts keep their address; different names
    collide with probability 1/(range size). 0x3334 (imcpy's default) and the broadcast and
    null addresses are never returned.
    """
    if not name:
        raise ValueError("system name must be a non-empty string")
    lo, hi = id_range
    if not (0 < lo <= hi < BROADCAST_ID):
        raise ValueError(f"invalid IMC id range {id_range!r}")
    span = hi - lo + 1
    h = zlib.crc32(name.encode("utf-8"))
    for attempt in range(span):
        candidate = lo + (h + attempt) % span
        if candidate not in (IMCPY_DEFAULT_ID, BROADCAST_ID, 0):
            return candidate
    raise ValueError(f"IMC id range {id_range!r} holds no usable id")


def vehicle_imc_id(name: str) -> int:
    """DUNE's id for a known simulator name, otherwise a stable id in `VEHICLE_ID_RANGE`."""
    return KNOWN_VEHICLE_IDS.get(name, derive_imc_id(name, VEHICLE_ID_RANGE))


def check_imc_id(imc_id: int) -> int:
    """Validate an IMC address for a system of our own; returns it."""
    if not isinstance(imc_id, int) or not (0 < imc_id < BROADCAST_ID):
        raise ValueError(f"IMC id must be an integer in 1..0xFFFE, got {imc_id!r}")
    return imc_id


def check_lat_lon(lat_deg: float, lon_deg: float) -> None:
    """Raise ValueError unless lat/lon are finite degrees inside [-90, 90] x [-180, 180]."""
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
        raise ValueError(f"latitude/longitude must be finite, got {lat_deg!r}, {lon_deg!r}")
    if not -90.0 <= lat_deg <= 90.0:
        raise ValueError(f"latitude {lat_deg!r} deg outside [-90, 90]")
    if not -180.0 <= lon_deg <= 180.0:
        raise ValueError(f"longitude {lon_deg!r} deg outside [-180, 180]")


def position_from_estimated_state(msg: imcpy.EstimatedState) -> Position:
    """Absolute position of an EstimatedState (reference lat/lon plus x/y/z offsets), at the
    message's timestamp (the vehicle's clock, seconds since the epoch)."""
    lat_rad, lon_rad, hae_m = toWGS84(msg)
    speed = math.hypot(msg.vx, msg.vy)
    depth = msg.depth if msg.depth >= 0 else msg.z
    return Position(
        lat_deg=math.degrees(lat_rad),
        lon_deg=math.degrees(lon_rad),
        depth_m=float(depth),
        height_m=float(hae_m),
        heading_deg=math.degrees(msg.psi) % 360.0,
        speed_m_s=float(speed),
        time_s=float(msg.timestamp),
    )


def distance_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Horizontal WGS-84 distance between two points at zero height."""
    return WGS84.distance(
        math.radians(lat1_deg), math.radians(lon1_deg), 0.0,
        math.radians(lat2_deg), math.radians(lon2_deg), 0.0,
    )


def displace_deg(lat_deg: float, lon_deg: float, north_m: float,
                 east_m: float) -> tuple[float, float]:
    """The point `north_m`/`east_m` metres from (lat, lon), in degrees."""
    lat, lon = WGS84.displace(math.radians(lat_deg), math.radians(lon_deg), north_m, east_m)
    return math.degrees(lat), math.degrees(lon)


def build_gps_fix(lat_deg: float, lon_deg: float, height_m: float = 0.0,
                  when_s: float | None = None) -> imcpy.GpsFix:
    """A GpsFix of type MANUAL_INPUT: a simulated DUNE vehicle jumps there (as from Neptus).

    DUNE's VSIM and GPS simulator read lat/lon (radians) and height of a MANUAL_INPUT fix and
    ignore its validity; the date, time and position bits are set so other readers accept it.
    """
    check_lat_lon(lat_deg, lon_deg)
    when = time.time() if when_s is None else when_s
    tm = time.gmtime(when)
    fix = imcpy.GpsFix()
    fix.type = imcpy.GpsFix.TypeEnum.MANUAL_INPUT
    bits = imcpy.GpsFix.ValidityBits
    fix.validity = bits.VALID_DATE | bits.VALID_TIME | bits.VALID_POS
    fix.utc_year = tm.tm_year
    fix.utc_month = tm.tm_mon
    fix.utc_day = tm.tm_mday
    fix.utc_time = float(when % 86400.0)
    fix.lat = math.radians(lat_deg)
    fix.lon = math.radians(lon_deg)
    fix.height = float(height_m)
    fix.satellites = 0
    return fix


def build_follow_reference_start(plan_id: str, control_src: int, control_ent: int,
                                 timeout_s: float, loiter_radius_m: float = 0.0,
                                 altitude_interval_m: float = 0.0,
                                 request_id: int = 0) -> imcpy.PlanControl:
    """PlanControl(REQUEST, START) carrying a one-maneuver plan: a FollowReference.

    `timeout_s` is the longest gap between References the vehicle tolerates (0 disables it);
    `loiter_radius_m` 0 means the vehicle's default.
    """
    if not plan_id:
        raise ValueError("plan_id must be a non-empty string")
    if not (math.isfinite(timeout_s) and timeout_s >= 0):
        raise ValueError(f"timeout_s must be >= 0, got {timeout_s!r}")
    if not (math.isfinite(loiter_radius_m) and loiter_radius_m >= 0):
        raise ValueError(f"loiter_radius_m must be >= 0, got {loiter_radius_m!r}")
    fr = imcpy.FollowReference()
    fr.control_src = control_src
    fr.control_ent = control_ent
    fr.timeout = float(timeout_s)
    fr.loiter_radius = float(loiter_radius_m)
    fr.altitude_interval = float(altitude_interval_m)
    man = imcpy.PlanManeuver()
    man.maneuver_id = FOLLOW_REFERENCE_MANEUVER_ID
    man.data = fr
    spec = imcpy.PlanSpecification()
    spec.plan_id = plan_id
    spec.start_man_id = FOLLOW_REFERENCE_MANEUVER_ID
    spec.description = "FollowReference plan driven by auvsampler"
    spec.maneuvers.append(man)
    pc = imcpy.PlanControl()
    pc.type = imcpy.PlanControl.TypeEnum.REQUEST
    pc.op = imcpy.PlanControl.OperationEnum.START
    pc.request_id = request_id & 0xFFFF
    pc.plan_id = plan_id
    pc.flags = 0
    pc.arg = spec
    return pc


def build_plan_stop(plan_id: str = "", request_id: int = 0) -> imcpy.PlanControl:
    """PlanControl(REQUEST, STOP): stops whatever plan the vehicle runs."""
    pc = imcpy.PlanControl()
    pc.type = imcpy.PlanControl.TypeEnum.REQUEST
    pc.op = imcpy.PlanControl.OperationEnum.STOP
    pc.request_id = request_id & 0xFFFF
    pc.plan_id = plan_id
    return pc


def build_reference(lat_deg: float, lon_deg: float, depth_m: float, speed_m_s: float,
                    final: bool = False, radius_m: float | None = None) -> imcpy.Reference:
    """A FollowReference target: location (radians on the wire), depth and speed in m/s.

    `final=True` adds MANDONE, which ends the maneuver (and the plan) successfully.
    """
    check_lat_lon(lat_deg, lon_deg)
    if not (math.isfinite(depth_m) and depth_m >= 0):
        raise ValueError(f"depth_m must be a finite depth >= 0, got {depth_m!r}")
    if not (math.isfinite(speed_m_s) and speed_m_s >= 0):
        raise ValueError(f"speed_m_s must be >= 0, got {speed_m_s!r}")
    ref = imcpy.Reference()
    ref.lat = math.radians(lat_deg)
    ref.lon = math.radians(lon_deg)
    dz = imcpy.DesiredZ()
    dz.value = float(depth_m)
    dz.z_units = imcpy.ZUnits.DEPTH
    ref.z = dz
    ds = imcpy.DesiredSpeed()
    ds.value = float(speed_m_s)
    ds.speed_units = imcpy.SpeedUnits.METERS_PS
    ref.speed = ds
    flags = _REF.LOCATION | _REF.SPEED | _REF.Z
    if radius_m is not None:
        if not (math.isfinite(radius_m) and radius_m >= 0):
            raise ValueError(f"radius_m must be >= 0, got {radius_m!r}")
        ref.radius = float(radius_m)
        flags |= _REF.RADIUS
    if final:
        flags |= _REF.MANDONE
    ref.flags = flags
    return ref


def proximity_names(proximity: int) -> list[str]:
    """Names of the proximity bits set in a FollowRefState (FAR, XY_NEAR, Z_NEAR, ...)."""
    bits = [("FAR", _PROX.FAR), ("XY_NEAR", _PROX.XY_NEAR), ("Z_NEAR", _PROX.Z_NEAR),
            ("XY_UNREACHABLE", _PROX.XY_UNREACHABLE), ("Z_UNREACHABLE", _PROX.Z_UNREACHABLE)]
    return [name for name, bit in bits if proximity & bit]


def wants_next_reference(msg: imcpy.FollowRefState) -> bool:
    """True when the vehicle has reached its current reference and can take the next one.

    The rule of the imcpy example and the seed: GOTO with XY_NEAR, or LOITER/HOVER/WAIT.
    """
    if msg.state == _FRS.GOTO:
        return bool(msg.proximity & _PROX.XY_NEAR)
    return msg.state in (_FRS.LOITER, _FRS.HOVER, _FRS.WAIT)


def parse_entity_list(text: str) -> dict[str, int]:
    """Parse EntityList.list ("Label=id;Label=id") into {label: id}; skips malformed items."""
    out: dict[str, int] = {}
    for item in text.split(";"):
        label, sep, value = item.rpartition("=")
        if not sep or not label:
            continue
        try:
            out[label] = int(value)
        except ValueError:
            continue
    return out


def format_entity_list(entities: dict[str, int]) -> str:
    """Format {label: id} as EntityList.list, ordered by id."""
    ordered = sorted(entities.items(), key=lambda kv: kv[1])
    return ";".join(f"{label}={eid}" for label, eid in ordered)
