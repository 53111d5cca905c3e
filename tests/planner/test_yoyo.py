"""Vehicles that fly depth: pitch-limited depth changes and yo-yo legs, in the fast simulator,
over IMC with the built-in vehicle, and samples taken at each point's depth."""

from __future__ import annotations

import asyncio
import itertools
import json
import math

import imcpy
import numpy as np
import pytest

from auvsampler import default_data_file
from auvsampler.actor.inputs import ActorLink
from auvsampler.agent.core_types import Waypoint
from auvsampler.depth_profile import DepthPlan, leg_profile, vertical_speed_m_s
from auvsampler.imc.link_config import LinkConfig
from auvsampler.imc.messages import Position, displace_deg, distance_m
from auvsampler.mission.config import ConfigError
from auvsampler.mission.config_parse import mission_from_dict
from auvsampler.mission.mission_fields import mission_grid
from auvsampler.vehicle_sim.kinematics import Kinematics, MotionCommand, VehicleLimits
from auvsampler.vehicle_sim.vehicle import VehicleSim, VehicleSimConfig
from auvsampler.vehicles.imc.ocean import OceanSampler
from auvsampler.vehicles.imc.timing import SampleTimer
from auvsampler.vehicles.imc.vehicle import ImcVehicle
from auvsampler.vehicles.kinematic import FieldSensor, KinematicVehicle, SimClock
from oceanserver import FieldSample, open_field

SIN15 = math.sin(math.radians(15.0))
LAT0, LON0 = 63.43, 7.60
_names = itertools.count()


# -- the profile ------------------------------------------------------------------------------
def test_yoyo_profile_turns_at_both_depths_within_the_pitch_limit():
    p = leg_profile(0.5, 0.5, (1.0, 10.0), 200.0, 15.0)
    x, d = np.array(p.distances_m), np.array(p.depths_m)
    assert x[0] == 0.0 and x[-1] == 200.0 and d[0] == 0.5
    assert list(d[1:-1]) == [10.0, 1.0, 10.0, 1.0, 10.0]  # the farther depth (10 m) first
    slopes = np.abs(np.diff(d) / np.diff(x))
    assert slopes == pytest.approx(SIN15)
    assert 1.0 <= d[-1] <= 10.0
    # from below the deep end, the shallow one is farther
    assert leg_profile(12.0, 0.5, (1.0, 10.0), 200.0, 15.0).depths_m[1] == 1.0


def test_hold_profile_goes_to_the_waypoint_depth_at_the_limit_and_holds():
    p = leg_profile(0.5, 5.0, None, 200.0, 15.0)
    assert p.depths_m == (0.5, 5.0, 5.0)
    assert p.distances_m[1] == pytest.approx(4.5 / SIN15)
    short = leg_profile(0.5, 5.0, None, 10.0, 15.0)  # too short to get there
    assert short.end_depth_m == pytest.approx(0.5 + 10.0 * SIN15)
    assert leg_profile(2.0, 2.0, None, 100.0, 15.0).depth_at(50.0) == 2.0


def test_lead_spaces_the_turn_points():
    p = leg_profile(0.5, 0.5, (1.0, 10.0), 200.0, 15.0, lead_m=20.0)
    assert p.distances_m[1] == pytest.approx(9.5 / SIN15 + 20.0)
    assert p.distances_m[2] - p.distances_m[1] == pytest.approx(9.0 / SIN15 + 20.0)
    assert list(p.depths_m[1:-1]) == [10.0, 1.0, 10.0]


def test_a_dwell_flies_level_at_each_shallow_turn():
    p = leg_profile(0.5, 0.5, (0.5, 17.5), 400.0, 15.0, dwell_m=60.0)
    x, d = np.array(p.distances_m), np.array(p.depths_m)
    dive_m = 17.0 / SIN15
    # a leg that starts at the shallow depth dives first, then dwells after each climb
    assert d[1] == 17.5 and x[1] == pytest.approx(dive_m)
    assert list(d[2:4]) == [0.5, 0.5] and x[3] - x[2] == pytest.approx(60.0)
    assert x[4] - x[3] == pytest.approx(dive_m) and d[4] == 17.5
    slopes = np.abs(np.diff(d) / np.diff(x))
    assert np.all(np.isclose(slopes, SIN15) | (slopes == 0.0))
    level = np.diff(x)[np.diff(d) == 0.0]
    assert level.sum() == pytest.approx(2 * 60.0)  # two climbs along the leg, two dwells
    # a dwell the leg's end cuts short ends the leg at the shallow depth
    cut = leg_profile(0.5, 0.5, (0.5, 17.5), 2 * dive_m + 20.0, 15.0, dwell_m=60.0)
    assert cut.end_depth_m == 0.5 and cut.distances_m[-1] == pytest.approx(2 * dive_m + 20.0)
    # without a dwell the profile is the plain one
    assert leg_profile(0.5, 0.5, (0.5, 17.5), 400.0, 15.0, dwell_m=0.0) == leg_profile(
        0.5, 0.5, (0.5, 17.5), 400.0, 15.0)
    with pytest.raises(ValueError, match="dwell_m"):
        leg_profile(0.5, 0.5, (0.5, 17.5), 400.0, 15.0, dwell_m=-1.0)


def test_a_depth_plan_records_its_dwell_only_when_it_has_one():
    plain = DepthPlan(0.5, (0.5, 8.0), 8.0)
    assert "dwell_m" not in plain.record()
    assert DepthPlan.from_record(plain.record()) == plain
    dwelling = DepthPlan(0.5, (0.5, 8.0), 8.0, dwell_m=40.0)
    assert dwelling.record()["dwell_m"] == 40.0
    assert DepthPlan.from_record(json.loads(json.dumps(dwelling.record()))) == dwelling


def test_bad_yoyo_and_pitch_are_refused():
    with pytest.raises(ValueError, match="shallow"):
        leg_profile(0.5, 0.5, (10.0, 1.0), 100.0, 15.0)
    with pytest.raises(ValueError, match="max_pitch"):
        leg_profile(0.5, 0.5, None, 100.0, 0.0)


# -- the fast simulator -----------------------------------------------------------------------
class _Reports:
    def __init__(self) -> None:
        self.fixes: list[tuple[float, float]] = []
        self.points: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.arrived_s: float | None = None

    def fix(self, name, t_s, lat_deg, lon_deg, depth_m) -> None:
        self.fixes.append((t_s, depth_m))

    def sample_points(self, name, times_s, lat_deg, lon_deg, depth_m) -> None:
        self.points.append((times_s, lat_deg, lon_deg, depth_m))

    def arrived(self, name, t_s) -> None:
        self.arrived_s = t_s


@pytest.fixture(scope="module")
def field():
    f = open_field(default_data_file())
    yield f
    f.close()


def _drive(field, waypoint_cell, depth_m, yoyo_m, speed=1.6, prefetch=None, dwell_m=0.0):
    grid = mission_grid(field, 10, 10, 200.0)
    clock = SimClock(lambda names, t, exact: vehicle.advance(t, exact))
    east, north = grid.cell_east_north_m(0, 0)
    vehicle = KinematicVehicle("v", grid, (float(east), float(north)), 0.5, speed, 0.0, clock,
                               1.0, 10.0, prefetch=prefetch, max_pitch_deg=15.0)
    reports = _Reports()
    vehicle.bind(reports)
    lat, lon = grid.east_north_m_to_latlon(*grid.cell_east_north_m(*waypoint_cell))
    vehicle.go_to(Waypoint(waypoint_cell, float(lat), float(lon),
                           DepthPlan(depth_m, yoyo_m, dwell_m=dwell_m), speed), 0.0)
    clock.run_until(1e5)
    return vehicle, reports


def _samples(reports):
    return [np.concatenate([p[k] for p in reports.points]) for k in range(4)]


def test_kinematic_yoyo_leg_respects_the_pitch_limit_and_turns_at_both_depths(field):
    vehicle, reports = _drive(field, (0, 3), 0.5, (1.0, 10.0))  # 600 m north
    times, _, _, depths = _samples(reports)
    assert reports.arrived_s == pytest.approx(600.0 / 1.6)
    rate = np.abs(np.diff(depths) / np.diff(times))
    assert rate.max() <= vertical_speed_m_s(1.6, 15.0) + 1e-9
    assert rate.max() == pytest.approx(1.6 * SIN15)
    assert depths.max() == pytest.approx(10.0, abs=0.5) and depths[5:].min() == pytest.approx(
        1.0, abs=0.5)
    # turns: where the depth changes direction, alternately at 10 m and at 1 m
    turn = np.flatnonzero(np.diff(np.sign(np.diff(depths))) != 0) + 1
    turn_depths = depths[turn]
    assert len(turn_depths) >= 4
    assert all(abs(d - (10.0 if k % 2 == 0 else 1.0)) < 0.5
               for k, d in enumerate(turn_depths))
    fix_depths = np.array([d for _, d in reports.fixes])
    assert fix_depths.max() == pytest.approx(10.0, abs=0.5)  # fixes report the depth too


def test_kinematic_yoyo_with_a_dwell_samples_the_shallow_depth_longer(field):
    _, plain = _drive(field, (0, 5), 0.5, (0.5, 17.5))  # 1 km north
    _, dwelling = _drive(field, (0, 5), 0.5, (0.5, 17.5), dwell_m=60.0)
    near_top = [int((np.abs(_samples(r)[3] - 0.5) <= 0.5).sum()) for r in (plain, dwelling)]
    # about 37 samples more per dwell at 1.6 m/s and 1 Hz, five dwells along the kilometre
    assert near_top[1] - near_top[0] > 4 * 60.0 / 1.6
    depths = _samples(dwelling)[3]
    assert depths.max() == pytest.approx(17.5, abs=0.5)  # it still dives to the deep end


def test_kinematic_vehicle_changes_depth_to_a_waypoint_and_holds_it(field):
    _, reports = _drive(field, (0, 2), 5.0, None)
    times, _, _, depths = _samples(reports)
    assert depths[0] == 0.5 and depths[-1] == 5.0
    reach_s = 4.5 / (1.6 * SIN15)
    assert np.all(depths[times >= reach_s + 1e-6] == 5.0)
    assert np.abs(np.diff(depths) / np.diff(times)).max() <= 1.6 * SIN15 + 1e-9


def test_a_vehicle_holding_its_depth_samples_at_that_depth_only(field):
    _, reports = _drive(field, (0, 2), 0.5, None)
    depths = _samples(reports)[3]
    assert np.all(depths == 0.5)


def test_field_sensor_samples_each_point_at_its_depth(field):
    grid = mission_grid(field, 10, 10, 200.0)
    sensor = FieldSensor(field, lambda t: np.full(np.shape(t), float(field.time_posix_s[0])))
    _, reports = _drive(field, (0, 3), 0.5, (1.0, 20.0), prefetch=sensor.prefetch)
    times, lat, lon, depths = _samples(reports)
    got: list[np.ndarray] = []
    sensor.request(times, lat, lon, depths, lambda t, a, b, d, v: got.append((d, v)))
    (d_back, values), = got
    assert np.array_equal(d_back, depths)
    t0 = float(field.time_posix_s[0])
    one_by_one = [field.sample(["temperature"], a, b, d, t0).values["temperature"][0]
                  for a, b, d in zip(lat, lon, depths, strict=True)]
    assert values == pytest.approx(one_by_one, abs=1e-9)
    at_surface = field.sample(["temperature"], lat, lon, 0.5, t0).values["temperature"]
    assert np.abs(values - at_surface).max() > 1e-3  # the field differs with depth here
    assert grid.n_layers == 1


# -- the IMC side: sample points and ocean server at the vehicle's depth ----------------------
def test_sample_timer_interpolates_the_depth():
    timer = SampleTimer(1.0)
    timer.fix(10.0, 63.0, 7.0, 1.0)
    pts = timer.fix(14.0, 63.00004, 7.0, 3.0)
    assert [p.depth_m for p in pts] == pytest.approx([1.5, 2.0, 2.5, 3.0])


def test_ocean_sampler_asks_at_each_points_depth():
    asked = []

    class Client:
        async def sample(self, names, points):
            asked.append(np.array(points))
            return FieldSample({"temperature": np.array(points)[:, 2] * 10.0},
                               np.full(len(points), None, dtype=object),
                               np.zeros(len(points), bool))

        async def close(self):
            pass

    got = []
    sampler = OceanSampler("127.0.0.1", 9, lambda t: t + 1000.0,
                           on_values=lambda *cols: got.append(cols))
    sampler.client = Client()
    sampler.submit(np.array([1.0, 2.0]), np.array([63.0, 63.0]), np.array([7.0, 7.0]),
                   np.array([0.5, 4.0]))
    asyncio.run(sampler._request(sampler._pending))
    assert asked[0][:, 2].tolist() == [0.5, 4.0]
    assert asked[0][:, 3].tolist() == [1001.0, 1002.0]
    _, _, _, depths, values = got[0]
    assert depths.tolist() == [0.5, 4.0] and values.tolist() == [5.0, 40.0]


# -- the built-in vehicle ---------------------------------------------------------------------
def test_vehicle_sim_kinematics_dive_at_the_pitch_limit():
    kin = Kinematics(LAT0, LON0, VehicleLimits(max_pitch_deg=15.0))
    lat, lon = displace_deg(LAT0, LON0, 1000, 0)
    kin.command = MotionCommand("goto", math.radians(lat), math.radians(lon), 50.0, 1.6)
    kin.step(10.0)
    assert kin.depth_m == pytest.approx(10.0 * 1.6 * SIN15)
    assert kin.north_m == pytest.approx(16.0)  # the horizontal speed is kept
    with pytest.raises(ValueError, match="pitch"):
        VehicleLimits(max_pitch_deg=0.0)


class _RecordingLink(ActorLink):
    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.track: list[tuple[float, float, float | None]] = []
        """(vehicle time, depth, depth of the current Reference)."""
        self.switches: list[tuple[float, float]] = []

    def on_position(self, position: Position) -> None:
        ref = self.session.last_reference if self.session is not None else None
        self.track.append((position.time_s, position.depth_m,
                           None if ref is None else ref.z.value))


def _imc_vehicle(link, arrived) -> ImcVehicle:
    return ImcVehicle(link, "v", depth_m=0.5, speed_m_s=1.6, max_pitch_deg=15.0,
                      followref_timeout_s=60.0, min_timeout_wall_s=5.0, restart_delay_s=1.0,
                      place=False, place_tolerance_m=5.0, place_timeout_s=5.0,
                      on_arrival=arrived.set, event=lambda *a, **k: None,
                      finishing=lambda: False)


async def _with_vehicle_sim(body, speed_factor: float = 50.0):
    sim = VehicleSim(VehicleSimConfig(imc_port=0, discovery_port=0, announce_ports=(),
                                      speed_factor=speed_factor))
    await sim.start()
    cfg = LinkConfig(f"test-yoyo-{next(_names)}", imc_port=0, discovery_port=0,
                     announce_ports=(), announce_to=(("127.0.0.1", sim.discovery_port),),
                     heartbeat_period_s=0.2)
    link = _RecordingLink(cfg, sim.system_name)
    arrived = asyncio.Event()
    vehicle = _imc_vehicle(link, arrived)
    link.attach(vehicle, None)  # type: ignore[arg-type]
    await link.start()
    try:
        await link.wait_for_vehicle(10.0)
        link.place_vehicle(LAT0, LON0)
        await link.wait_until(lambda: distance_m(link.position.lat_deg, link.position.lon_deg,
                                                 LAT0, LON0) < 1.0, 5.0, what="placement")
        # References are re-sent every second of vehicle time once its clock rate is known
        await link.wait_until(lambda: link.vehicle_clock_rate is not None, 5.0,
                              what="clock rate")
        await body(sim, link, vehicle, arrived)
    finally:
        await link.close()
        await sim.close()


def test_vehicle_sim_follows_a_yoyo_leg_over_imc():
    lat, lon = displace_deg(LAT0, LON0, 400.0, 0.0)
    wp = Waypoint((0, 2), lat, lon, DepthPlan(0.5, (1.0, 8.0)), 1.6)

    async def body(sim, link, vehicle, arrived):
        vehicle.go_to(wp, 0.0)
        await asyncio.sleep(0.05)
        refs = list(vehicle.references)
        assert [d for _, _, d in refs[:-1]] == [8.0, 1.0] * ((len(refs) - 1) // 2) + \
            [8.0] * ((len(refs) - 1) % 2)
        assert len(refs) >= 5 and refs[-1][:2] == (lat, lon)
        await asyncio.wait_for(arrived.wait(), 30.0)
        assert vehicle.reference_index == len(refs) - 1
        vlat, vlon = (math.degrees(v) for v in sim.kinematics.absolute_lat_lon_rad())
        assert distance_m(vlat, vlon, lat, lon) < 15.0  # DUNE's horizontal tolerance
        ref = link.session.last_reference
        assert ref.z.z_units == imcpy.ZUnits.DEPTH
        assert ref.z.value == pytest.approx(refs[-1][2])
        track = [(t, d, z) for t, d, z in link.track if z is not None]
        times = np.array([t for t, _, _ in track])
        depths = np.array([d for _, d, _ in track])
        assert depths.max() > 7.0 and depths[times > times[0] + 60].min() < 2.0
        # over 4 fixes (2 s of vehicle time), so the stamps' jitter does not count
        dt = times[4:] - times[:-4]
        rate = np.abs(depths[4:] - depths[:-4])[dt > 1.0] / dt[dt > 1.0]
        assert rate.max() <= 1.6 * SIN15 * 1.05
        # each turn is taken within the vertical tolerance of its depth: the vehicle's depth
        # when the next Reference takes over is within 2 m of the one it reached
        for k in range(1, len(track)):
            if track[k][2] != track[k - 1][2]:
                assert abs(track[k][1] - track[k - 1][2]) < 2.0
        # and it follows each Reference: never farther than the depth it has to cover
        for (_, d0, z0), (_, d1, z1) in itertools.pairwise(track):
            if z0 == z1:
                assert abs(d1 - z1) <= abs(d0 - z0) + 0.05

    asyncio.run(asyncio.wait_for(_with_vehicle_sim(body), 60.0))


def test_a_dwell_is_one_more_reference_at_the_shallow_depth():
    class _Link:
        position = Position(LAT0, LON0, 0.5, 0.0)

    lat, lon = displace_deg(LAT0, LON0, 600.0, 0.0)
    plain = _imc_vehicle(_Link(), asyncio.Event())
    dwelling = _imc_vehicle(_Link(), asyncio.Event())
    refs = plain.leg_references(Waypoint((0, 3), lat, lon, DepthPlan(0.5, (0.5, 8.0)), 1.6))
    with_dwell = dwelling.leg_references(
        Waypoint((0, 3), lat, lon, DepthPlan(0.5, (0.5, 8.0), dwell_m=100.0), 1.6))
    depths = [d for _, _, d in with_dwell[:-1]]
    assert depths[:4] == [8.0, 0.5, 0.5, 8.0]  # dive, climb, the dwell's end, dive
    along = [distance_m(LAT0, LON0, a, b) for a, b, _ in with_dwell]
    assert along[2] - along[1] == pytest.approx(100.0, abs=0.5)
    assert len(with_dwell) < len(refs)  # fewer turns along the same leg
    assert with_dwell[-1][:2] == (lat, lon)


def test_a_plain_waypoints_reference_carries_its_depth():
    lat, lon = displace_deg(LAT0, LON0, 150.0, 0.0)
    wp = Waypoint((0, 1), lat, lon, DepthPlan(3.0), 1.6)

    async def body(sim, link, vehicle, arrived):
        vehicle.go_to(wp, 0.0)
        await asyncio.wait_for(arrived.wait(), 20.0)
        assert vehicle.references == [(lat, lon, 3.0)]
        ref = link.session.last_reference
        assert (ref.z.value, ref.z.z_units) == (3.0, imcpy.ZUnits.DEPTH)
        assert link.position.depth_m == pytest.approx(3.0, abs=2.0)

    asyncio.run(asyncio.wait_for(_with_vehicle_sim(body), 60.0))


# -- configuration ----------------------------------------------------------------------------
def _mission(**vehicle):
    return {"name": "t", "vehicles": [{"name": "v", "start_cell": [0, 0], **vehicle}]}


def test_max_pitch_is_configured_per_vehicle_and_validated():
    assert mission_from_dict(_mission()).vehicles[0].max_pitch_deg == 15.0
    assert mission_from_dict(_mission(max_pitch_deg=20)).vehicles[0].max_pitch_deg == 20.0
    for bad in (0, -5, 60, "steep"):
        with pytest.raises(ConfigError, match="max_pitch_deg"):
            mission_from_dict(_mission(max_pitch_deg=bad))
