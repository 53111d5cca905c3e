"""The vehicle-sim's FollowReference maneuver and kinematics, without sockets."""

from __future__ import annotations

import math
import time

import imcpy
import pytest

from auvsampler.imc.messages import build_reference, displace_deg, distance_m
from auvsampler.vehicle_sim.followref import (
    PATH_ERROR,
    TIMEOUT_ERROR,
    FollowReferenceManeuver,
    FollowRefParams,
)
from auvsampler.vehicle_sim.kinematics import (
    AcceleratedClock,
    Kinematics,
    MotionCommand,
    VehicleLimits,
)

ST = imcpy.FollowRefState.StateEnum
PX = imcpy.FollowRefState.ProximityBits
LAT0, LON0 = 63.43, 7.60
SRC, ENT = 0x4100, 2


def make(timeout_s: float = 30.0, control_src: int = SRC, control_ent: int = ENT):
    spec = imcpy.FollowReference()
    spec.control_src, spec.control_ent, spec.timeout = control_src, control_ent, timeout_s
    kin = Kinematics(LAT0, LON0)
    return FollowReferenceManeuver(spec, FollowRefParams(), now_s=0.0), kin


def position(kin: Kinematics) -> tuple[float, float]:
    lat, lon = kin.absolute_lat_lon_rad()
    return math.degrees(lat), math.degrees(lon)


def run(man: FollowReferenceManeuver, kin: Kinematics, t0: float, t1: float, dt: float = 0.5):
    t = t0
    while t < t1:
        kin.step(dt)
        t += dt
        ev = man.tick(t, kin)
        if ev.error or ev.done:
            return t, ev
    return t, None


def test_starts_waiting_and_ignores_foreign_sources():
    man, kin = make()
    ev = man.start_event()
    assert ev.follow_ref_state.state == ST.WAIT
    assert ev.follow_ref_state.proximity == PX.FAR
    assert (ev.follow_ref_state.control_src, ev.follow_ref_state.control_ent) == (SRC, ENT)
    ref = build_reference(*displace_deg(LAT0, LON0, 200, 0), 0.0, 1.5)
    assert man.on_reference(ref, SRC + 1, ENT, 1.0, kin).follow_ref_state is None
    assert man.on_reference(ref, SRC, ENT + 1, 1.0, kin).follow_ref_state is None
    assert kin.command.mode == "idle"
    frs = man.on_reference(ref, SRC, ENT, 1.0, kin).follow_ref_state
    assert frs.state == ST.GOTO and frs.proximity == PX.Z_NEAR  # at the surface already
    assert kin.command.mode == "goto"


def test_any_source_accepted_with_wildcards():
    man, kin = make(control_src=0xFFFF, control_ent=0xFF)
    ref = build_reference(*displace_deg(LAT0, LON0, 200, 0), 0.0, 1.5)
    assert man.on_reference(ref, 0x1234, 7, 1.0, kin).follow_ref_state is not None


def test_goto_reaches_xy_near_then_hover_at_surface():
    man, kin = make()
    target = displace_deg(LAT0, LON0, 300, 0)
    ref = build_reference(*target, 0.0, 1.5)
    man.on_reference(ref, SRC, ENT, 0.0, kin)
    t, states = 0.0, []
    while t < 400:
        t, ev = run(man, kin, t, t + 1.0)
        assert ev is None
        frs = man.on_reference(ref, SRC, ENT, t, kin).follow_ref_state
        states.append((t, frs.state, frs.proximity))
        if frs.state == ST.HOVER:
            break
    first_near = next(s for s in states if s[2] & PX.XY_NEAR)
    # 300 m at 1.5 m/s: 15 m tolerance reached after (300-15)/1.5 = 190 s
    assert first_near[0] == pytest.approx(190, abs=2)
    assert first_near[1] == ST.GOTO
    assert states[-1][1] == ST.HOVER
    assert distance_m(*position(kin), *target) < 8.0
    assert kin.command.mode == "idle"  # DUNE drops the control loops when hovering


def test_loiter_below_surface_circles_at_radius():
    man, kin = make()
    target = displace_deg(LAT0, LON0, 0, 100)
    ref = build_reference(*target, 5.0, 1.2)
    t = 0.0
    man.on_reference(ref, SRC, ENT, t, kin)
    for _ in range(400):
        t, _ = run(man, kin, t, t + 1.0)
        frs = man.on_reference(ref, SRC, ENT, t, kin).follow_ref_state
        if frs.state == ST.LOITER:
            break
    assert frs.state == ST.LOITER and frs.proximity == PX.XY_NEAR | PX.Z_NEAR
    dists = []
    for _ in range(120):
        t, _ = run(man, kin, t, t + 1.0)
        man.on_reference(ref, SRC, ENT, t, kin)
        dists.append(distance_m(*position(kin), *target))
    assert max(dists[30:]) < 7.5 + 2.0 and min(dists[30:]) > 7.5 - 2.0
    assert kin.depth_m == pytest.approx(5.0, abs=0.5)


def test_new_location_goes_back_to_goto():
    man, kin = make()
    near = build_reference(*displace_deg(LAT0, LON0, 5, 0), 0.0, 1.5)
    frs = man.on_reference(near, SRC, ENT, 0.0, kin).follow_ref_state
    assert frs.state == ST.HOVER  # new reference already within tolerance, at the surface
    far = build_reference(*displace_deg(LAT0, LON0, 500, 0), 0.0, 1.5)
    frs = man.on_reference(far, SRC, ENT, 1.0, kin).follow_ref_state
    assert frs.state == ST.GOTO and frs.proximity == PX.Z_NEAR


def test_deep_target_far_reports_far():
    man, kin = make()
    ref = build_reference(*displace_deg(LAT0, LON0, 500, 0), 10.0, 1.5)
    frs = man.on_reference(ref, SRC, ENT, 0.0, kin).follow_ref_state
    assert frs.proximity == PX.FAR


def test_reference_timeout_ends_with_dune_error():
    man, kin = make(timeout_s=20.0)
    ref = build_reference(*displace_deg(LAT0, LON0, 1000, 0), 0.0, 1.5)
    man.on_reference(ref, SRC, ENT, 0.0, kin)
    t, ev = run(man, kin, 0.0, 60.0)
    assert ev is not None and ev.error == TIMEOUT_ERROR
    assert ev.follow_ref_state.state == ST.TIMEOUT
    assert t == pytest.approx(20.5, abs=0.01)
    assert kin.command.mode == "idle"


def test_zero_timeout_never_fires():
    man, kin = make(timeout_s=0.0)
    man.on_reference(build_reference(*displace_deg(LAT0, LON0, 5000, 0), 0.0, 1.5),
                     SRC, ENT, 0.0, kin)
    assert run(man, kin, 0.0, 300.0)[1] is None


def test_mandone_ends_successfully():
    man, kin = make()
    target = displace_deg(LAT0, LON0, 100, 0)
    man.on_reference(build_reference(*target, 0.0, 1.5), SRC, ENT, 0.0, kin)
    ev = man.on_reference(build_reference(*target, 0.0, 1.5, final=True), SRC, ENT, 1.0, kin)
    assert ev.done and ev.follow_ref_state is None
    assert man.tick(100.0, kin).error == ""  # no timeout after the end


def test_path_error_when_references_stop_at_the_end_point():
    man, kin = make(timeout_s=300.0)
    ref = build_reference(*displace_deg(LAT0, LON0, 60, 0), 0.0, 1.5)
    man.on_reference(ref, SRC, ENT, 0.0, kin)
    t, ev = run(man, kin, 0.0, 200.0)
    assert ev is not None and ev.error == PATH_ERROR
    # nearby (within 5 s of travel = 7.5 m) after ~35 s, then 5 s without a new path
    assert t == pytest.approx(60 / 1.5 - 5 + 5, abs=1.5)


def test_default_speed_and_percent_speed():
    man, kin = make()
    ref = build_reference(*displace_deg(LAT0, LON0, 500, 0), 0.0, 1.0)
    ref.flags &= ~imcpy.Reference.FlagsBits.SPEED
    ref.speed = None
    man.on_reference(ref, SRC, ENT, 0.0, kin)
    assert kin.command.speed_m_s == pytest.approx(1.2)
    pct = build_reference(*displace_deg(LAT0, LON0, 600, 0), 0.0, 1.0)
    pct.speed.speed_units = imcpy.SpeedUnits.PERCENTAGE
    pct.speed.value = 50.0
    man.on_reference(pct, SRC, ENT, 1.0, kin)
    assert kin.command.speed_m_s == pytest.approx(1.0)


def test_kinematics_speed_limit_and_vertical_rate():
    kin = Kinematics(LAT0, LON0, VehicleLimits(max_speed_m_s=2.0, vertical_speed_m_s=0.3))
    lat, lon = displace_deg(LAT0, LON0, 0, 1000)
    kin.command = MotionCommand("goto", math.radians(lat), math.radians(lon), 20.0, 5.0)
    kin.step(10.0)
    assert kin.east_m == pytest.approx(20.0, abs=1e-6)
    assert kin.speed_m_s == pytest.approx(2.0)
    assert kin.depth_m == pytest.approx(3.0)
    assert math.degrees(kin.heading_rad) == pytest.approx(90.0)
    kin.command = MotionCommand("idle")
    kin.step(5.0)
    assert kin.depth_m == pytest.approx(2.0)  # floats up at 0.2 m/s
    kin.reset_origin(math.radians(60.0), math.radians(5.0), 0.0)
    assert position(kin) == pytest.approx((60.0, 5.0)) and kin.depth_m == 0.0


def test_sim_clock_runs_k_times_faster():
    clock = AcceleratedClock(40.0, start_s=1000.0)
    t0 = clock.now()
    time.sleep(0.05)
    assert clock.now() - t0 == pytest.approx(40 * 0.05, rel=0.5)
    assert clock.wall_to_sim(2.0) == 80.0
    with pytest.raises(ValueError, match="speed factor"):
        AcceleratedClock(0.0)


def test_anchored_sim_clocks_agree_and_a_restarted_one_carries_on():
    anchor = time.time() - 10.0
    first = AcceleratedClock(50.0, anchor_s=anchor)
    time.sleep(0.05)
    again = AcceleratedClock(50.0, anchor_s=anchor)  # a vehicle-sim started again
    assert again.now() == pytest.approx(first.now(), abs=0.5)
    assert first.now() == pytest.approx(anchor + 50.0 * (time.time() - anchor), abs=0.5)
    with pytest.raises(ValueError, match="not a past POSIX time"):
        AcceleratedClock(50.0, anchor_s=time.time() + 100.0)
    with pytest.raises(ValueError, match="not both"):
        AcceleratedClock(50.0, start_s=0.0, anchor_s=anchor)
