"""The FollowReference maneuver as DUNE's AUV implementation runs it, without sockets.

Rules mirrored from DUNE (Maneuver.FollowReference.AUV with lauv-simulator-1's settings):
- References from another control_src/control_ent are ignored (0xFFFF / 0xFF accept any).
- Every accepted Reference is answered with a FollowRefState.
- XY_NEAR when the horizontal distance is below |radius| + 15 m, Z_NEAR when the depth error
  is below 1 m (lauv's 'Vertical Tolerance'; DUNE's built-in default is 2 m), FAR when neither.
- State: a new reference gives GOTO (or ELEVATOR/HOVER/LOITER when already there); the same
  reference again moves GOTO to LOITER (below the surface) or HOVER (at the surface) once the
  path follower is "near" the end point (within 'Time Of Arrival Factor' 5 s of travel).
- No speed in the Reference: 1.2 m/s (lauv's 'Default Speed'); no z: depth 0.
- Flag MANDONE ends the maneuver (success); no Reference for `timeout` seconds ends it with
  FollowRefState TIMEOUT and the error "reference source timed out" (timeout 0 disables it).
- Path Control's "expected new path control reference": a GOTO that stays near its end point
  for 5 s without a new path makes the vehicle fail the plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import imcpy

from auvsampler.vehicle_sim.kinematics import Kinematics, MotionCommand

_FRS = imcpy.FollowRefState.StateEnum
_PROX = imcpy.FollowRefState.ProximityBits
_REF = imcpy.Reference.FlagsBits

TIMEOUT_ERROR = "reference source timed out"
MANDONE_INFO = "maneuver terminated by reference source"
PATH_ERROR = "expected new path control reference"


@dataclass
class FollowRefParams:
    """Tunables, defaulting to DUNE's values for lauv-simulator-1."""

    horizontal_tolerance_m: float = 15.0
    vertical_tolerance_m: float = 1.0
    loiter_radius_m: float = 7.5
    default_speed_m_s: float = 1.2
    default_depth_m: float = 0.0
    arrival_time_factor_s: float = 5.0
    new_ref_timeout_s: float = 5.0
    max_speed_m_s: float = 2.0
    """For speeds given in percent (100 % = this speed)."""
    rpm_per_m_s: float = 1000.0
    """For speeds given in RPM (an approximation of a LAUV's propeller)."""


@dataclass
class ManeuverEvent:
    """Outcome of feeding the maneuver: a FollowRefState to send and/or an end."""

    follow_ref_state: imcpy.FollowRefState | None = None
    done: bool = False
    error: str = ""


def _speed_m_s(speed: imcpy.DesiredSpeed, params: FollowRefParams) -> float:
    if speed.speed_units == imcpy.SpeedUnits.PERCENTAGE:
        return speed.value / 100.0 * params.max_speed_m_s
    if speed.speed_units == imcpy.SpeedUnits.RPM:
        return speed.value / params.rpm_per_m_s
    return speed.value


def _same_reference(a: imcpy.Reference | None, b: imcpy.Reference | None) -> bool:
    if a is None or b is None:
        return a is b
    if (a.flags, a.lat, a.lon, a.radius) != (b.flags, b.lat, b.lon, b.radius):
        return False
    for x, y in ((a.z, b.z), (a.speed, b.speed)):
        if (x is None) != (y is None):
            return False
        if x is not None and not x.fields_equal(y):
            return False
    return True


class FollowReferenceManeuver:
    """One FollowReference execution. Feed it References and ticks; it drives Kinematics."""

    def __init__(self, spec: imcpy.FollowReference, params: FollowRefParams, now_s: float):
        self.spec = spec
        self.params = params
        self.state = _FRS.WAIT
        self.proximity = _PROX.FAR
        self.cur_ref: imcpy.Reference | None = None
        self.last_ref: imcpy.Reference | None = None
        self.last_ref_time_s = now_s
        self.target: tuple[float, float, float, float] | None = None
        """lat_rad, lon_rad, depth_m, speed_m_s of the current path end."""
        self.nearby = False
        self.t_nearby_s: float | None = None
        self.ended = False

    # ------------------------------------------------------------ messages
    def state_message(self, reference: imcpy.Reference | None = None) -> imcpy.FollowRefState:
        msg = imcpy.FollowRefState()
        msg.control_src = self.spec.control_src
        msg.control_ent = self.spec.control_ent
        msg.state = self.state
        msg.proximity = self.proximity
        if reference is not None:
            msg.reference = reference
        return msg

    def start_event(self) -> ManeuverEvent:
        """What the vehicle sends when the maneuver starts: FollowRefState WAIT/FAR."""
        return ManeuverEvent(follow_ref_state=self.state_message())

    def accepts(self, src: int, src_ent: int) -> bool:
        return self.spec.control_src in (0xFFFF, src) and self.spec.control_ent in (0xFF, src_ent)

    # ------------------------------------------------------------ references
    def on_reference(self, ref: imcpy.Reference, src: int, src_ent: int, now_s: float,
                     kin: Kinematics) -> ManeuverEvent:
        """Handle a Reference; returns the FollowRefState to send (None if ignored)."""
        if self.ended or not self.accepts(src, src_ent):
            return ManeuverEvent()
        self.last_ref_time_s = now_s
        previous = self.cur_ref
        self.last_ref = previous
        if ref.flags & _REF.LOCATION:
            self.cur_ref = ref
        if ref.flags & _REF.MANDONE:
            self.state, self.proximity = _FRS.WAIT, _PROX.FAR
            self.ended = True
            kin.command = MotionCommand(mode="idle")
            return ManeuverEvent(done=True)
        return ManeuverEvent(follow_ref_state=self._guide(ref, kin, now_s))

    def _resolve(self, ref: imcpy.Reference, kin: Kinematics) -> tuple[float, float, float, float]:
        p = self.params
        cur = self.cur_ref
        if ref.flags & _REF.LOCATION:
            lat, lon = ref.lat, ref.lon
        elif cur is not None and cur.flags & _REF.LOCATION:
            lat, lon = cur.lat, cur.lon
        else:
            lat, lon = kin.absolute_lat_lon_rad()
        if ref.flags & _REF.SPEED and ref.speed is not None:
            speed = _speed_m_s(ref.speed, p)
        elif cur is not None and cur.speed is not None:
            speed = _speed_m_s(cur.speed, p)
        else:
            speed = p.default_speed_m_s
        zref = ref.z if (ref.flags & _REF.Z and ref.z is not None) else (
            cur.z if cur is not None and cur.z is not None else None)
        if zref is None:
            depth = p.default_depth_m
        elif zref.z_units == imcpy.ZUnits.DEPTH:
            depth = zref.value
        else:
            depth = kin.depth_m  # altitude/height references: hold the current depth
        return lat, lon, max(depth, 0.0), max(speed, 0.0)

    def _radius(self, ref: imcpy.Reference) -> float:
        if ref.flags & _REF.RADIUS:
            return abs(ref.radius)
        if self.cur_ref is not None and self.cur_ref.radius != 0:
            return abs(self.cur_ref.radius)
        return self.spec.loiter_radius if self.spec.loiter_radius > 0 else \
            self.params.loiter_radius_m

    def _guide(self, ref: imcpy.Reference, kin: Kinematics, now_s: float) -> imcpy.FollowRefState:
        p = self.params
        lat, lon, depth, speed = self._resolve(ref, kin)
        xy_dist = kin.horizontal_distance_to(lat, lon)
        z_dist = abs(depth - kin.depth_m)
        radius_flag = abs(ref.radius) if ref.flags & _REF.RADIUS else 0.0
        at_z = z_dist < p.vertical_tolerance_m
        at_xy = xy_dist < radius_flag + p.horizontal_tolerance_m
        at_surface = depth == 0.0
        same = bool(ref.flags & _REF.START_POINT) or _same_reference(ref, self.last_ref)
        prev = self.state
        if same and prev != _FRS.WAIT:
            if prev == _FRS.GOTO:
                if self.nearby:
                    if at_z:
                        self.state = _FRS.HOVER if at_surface else _FRS.LOITER
                    else:
                        self.state = _FRS.ELEVATOR
            elif prev == _FRS.HOVER:
                if not at_xy:
                    self.state = _FRS.GOTO
            elif prev == _FRS.ELEVATOR and at_z:
                self.state = _FRS.HOVER if at_surface else _FRS.LOITER
        else:
            if not at_xy:
                self.state = _FRS.GOTO
            elif not at_z:
                self.state = _FRS.ELEVATOR
            else:
                self.state = _FRS.HOVER if at_surface else _FRS.LOITER
        prox = 0
        if at_z:
            prox |= _PROX.Z_NEAR
        if at_xy:
            prox |= _PROX.XY_NEAR
        if not at_z and not at_xy:
            prox = _PROX.FAR
        self.proximity = prox
        new_target = (lat, lon, depth, speed)
        if new_target != self.target or self.state != prev:
            self.target = new_target
            self._command(kin, now_s)
        return self.state_message(ref)

    def _command(self, kin: Kinematics, now_s: float) -> None:
        assert self.target is not None
        lat, lon, depth, speed = self.target
        if speed <= 0:
            kin.command = MotionCommand(mode="idle")
        elif self.state in (_FRS.LOITER, _FRS.ELEVATOR):
            radius = self._radius(self.cur_ref) if self.cur_ref is not None else \
                self.params.loiter_radius_m
            kin.command = MotionCommand("loiter", lat, lon, depth, speed, radius,
                                        clockwise=not (self.cur_ref is not None
                                                       and self.cur_ref.radius < 0))
        elif self.state == _FRS.HOVER:
            # DUNE sends the path, then disables the control loops: the vehicle drifts
            kin.command = MotionCommand(mode="idle")
        else:
            kin.command = MotionCommand("goto", lat, lon, depth, speed)
        self.nearby = False
        self.t_nearby_s = None
        self._update_nearby(kin, now_s)

    # ------------------------------------------------------------ time
    def _update_nearby(self, kin: Kinematics, now_s: float) -> None:
        if self.target is None or kin.command.mode != "goto" or self.nearby:
            return
        lat, lon, _, speed = self.target
        if kin.horizontal_distance_to(lat, lon) <= max(speed * self.params.arrival_time_factor_s,
                                                       1.0):
            self.nearby = True
            self.t_nearby_s = now_s

    def tick(self, now_s: float, kin: Kinematics) -> ManeuverEvent:
        """Check the reference timeout and the path follower after the vehicle moved."""
        if self.ended:
            return ManeuverEvent()
        self._update_nearby(kin, now_s)
        if self.spec.timeout > 0 and now_s - self.last_ref_time_s > self.spec.timeout:
            self.state = _FRS.TIMEOUT
            self.ended = True
            kin.command = MotionCommand(mode="idle")
            return ManeuverEvent(follow_ref_state=self.state_message(self.cur_ref),
                                 error=TIMEOUT_ERROR)
        if (self.nearby and self.state == _FRS.GOTO and self.t_nearby_s is not None
                and now_s - self.t_nearby_s >= self.params.new_ref_timeout_s):
            self.ended = True
            kin.command = MotionCommand(mode="idle")
            return ManeuverEvent(error=PATH_ERROR)
        return ManeuverEvent()
