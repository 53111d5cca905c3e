"""One test of a vehicle that jumped (placed or rebooted), used by the mission's track and by
the IMC sample timer alike."""

from __future__ import annotations

from auvsampler.imc.messages import displace_deg
from auvsampler.motion import jumped
from auvsampler.vehicles.imc.timing import SampleTimer


def test_a_jump_is_farther_than_three_times_the_vehicle_s_reach_plus_50_m():
    assert not jumped(3 * 10 * 1.6 + 50.0, 10.0, 1.6)
    assert jumped(3 * 10 * 1.6 + 50.1, 10.0, 1.6)
    assert jumped(51.0, 0.0, 1.6)
    assert not jumped(3 * 10 * 1.0 + 49.0, 10.0, 0.2)  # a slow vehicle: 1 m/s at least


def test_the_sample_timer_bridges_what_is_not_a_jump_and_only_that():
    lat0, lon0 = 63.0, 7.0
    for moved_m, bridged in ((70.0, True), (120.0, False)):  # 10 s at 1.6 m/s: 98 m the limit
        timer = SampleTimer(1.0, speed_m_s=1.6)
        timer.fix(0.0, lat0, lon0)
        lat, lon = displace_deg(lat0, lon0, moved_m, 0.0)
        points = timer.fix(10.0, lat, lon)
        assert (len(points) == 10) is bridged, (moved_m, points)
        assert jumped(moved_m, 10.0, 1.6) is not bridged
