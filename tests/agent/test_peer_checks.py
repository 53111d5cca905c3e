"""What a vehicle refuses of its peers: every check, counted per peer and reason, never raised."""

from __future__ import annotations

import math

import numpy as np

from auvsampler.agent.peer_checks import (
    BURST_CELLS,
    CLOCK_SLACK_WALL_S,
    RATE_CELLS_PER_PERIOD,
    PeerChecks,
)
from auvsampler.agent.peer_exchange import PeerStatus, SharedCell, SharePacket
from auvsampler.agent.plausible import PlausibleRange
from auvsampler.agent.sharing import PeerSharing
from auvsampler.grid import MissionGrid
from auvsampler.imc.peer_codec import HistoricDataCodec, encode_share
from auvsampler.mission.config import CommunicationConfig
from auvsampler.mission.links import LinkModel

GRID = MissionGrid(63.47, 7.52, 20, 20, 100.0)
START = 1_797_000_000.0
FLEET = frozenset({"me", "peer", "third"})


def _checks() -> PeerChecks:
    return PeerChecks(GRID, PlausibleRange(7.0, 8.5), FLEET, duration_s=3600.0,
                      share_period_s=5.0)


def _cell(seq: int, value: float = 7.5, t: float = 100.0, source: str = "peer",
          cell: tuple[int, int] = (3, 4), layer: int = 0) -> SharedCell:
    return SharedCell(source, seq, cell, value, START + t, layer)


def _sharing(checks: PeerChecks | None) -> PeerSharing:
    links = LinkModel(CommunicationConfig(), np.random.default_rng(0))
    sharing = PeerSharing("me", ("peer",), GRID, 1e-6, links, HistoricDataCodec(GRID, 1),
                          lambda *a: None, checks=checks)
    sharing.start_posix_s = START
    return sharing


def test_each_check_names_its_reason():
    checks = _checks()
    held = {("peer", 0): _cell(0)}
    cells = [
        _cell(0),                                  # a repeat of what is held: passes
        _cell(1),                                  # new, fine
        _cell(0, value=7.9),                       # id 0 again with another value
        _cell(2, value=1e6), _cell(3, value=-1e6), _cell(4, value=math.nan),
        _cell(5, value=12.0),                      # 3.5 C above the forecast: plausible
        _cell(6, value=14.0),                      # 5.5 C above: not
        _cell(7, t=-4300.0),                       # over a mission before it began
        _cell(8, t=900.0),                         # 800 s after the receiver's clock
        _cell(9, t=4800.0),                        # after the mission's end
        _cell(10, source="stranger"),              # no vehicle of the mission
        _cell(10**9),                              # a sequence no vehicle could reach
        _cell(11, cell=(20, 0)), _cell(12, layer=1),
    ]
    passed = checks.cells("peer", SharePacket(cells=cells), 100.0, START,
                          lambda s, q: held.get((s, q)))
    assert [c.sequence for c in passed] == [0, 1, 5]
    assert checks.by_peer() == {"peer": {
        "id_reused": 1, "implausible": 3, "not_finite": 1, "time_outside_mission": 2,
        "time_in_future": 1, "unknown_source": 1, "implausible_sequence": 1,
        "outside_grid": 1, "unknown_layer": 1}}
    assert checks.new_since_report() is not None and checks.new_since_report() is None


def test_the_clock_slack_is_wall_seconds_of_the_vehicles_clock():
    # a simulator 50 times fast: clocks 600 wall seconds apart are 30 000 s of its clock apart
    fast = _checks()
    fast.vehicle_clock_rate = 50.0
    assert fast.clock_slack_s == 50.0 * CLOCK_SLACK_WALL_S == 30_000.0
    ahead = [_cell(1, t=100.0 + 20_000.0), _cell(2, t=100.0 + 31_000.0)]
    passed = fast.cells("peer", SharePacket(cells=ahead), 100.0, START, lambda s, q: None)
    assert [c.sequence for c in passed] == [1]
    assert fast.by_peer() == {"peer": {"time_in_future": 1}}
    # the same cells on a vehicle whose clock keeps real time: 600 s, both refused
    real = _checks()
    assert real.clock_slack_s == CLOCK_SLACK_WALL_S
    assert real.cells("peer", SharePacket(cells=ahead), 100.0, START, lambda s, q: None) == []
    assert real.by_peer() == {"peer": {"time_outside_mission": 2}}


def test_a_flood_is_cut_to_the_policy_rate():
    checks = _checks()
    sent = passed = 0
    for k in range(100):                       # 600 cells a second for 100 s (repeats too)
        cells = [_cell(j % 150) for j in range(600 * k, 600 * (k + 1))]
        sent += len(cells)
        passed += len(checks.cells("peer", SharePacket(cells=cells), float(k) + 600.0, START,
                                   lambda s, q: None))
    allowed = BURST_CELLS + RATE_CELLS_PER_PERIOD / 5.0 * 99
    assert passed == int(allowed)
    assert checks.by_peer()["peer"]["rate_limited"] == sent - passed
    # a peer catching up after a silence (60 cells every 5 s) is never cut
    calm = _checks()
    for k in range(200):
        cells = [_cell(j % 150) for j in range(60 * k, 60 * (k + 1))]
        assert len(calm.cells("peer", SharePacket(cells=cells), 5.0 * k + 600.0, START,
                              lambda s, q: None)) == 60
    assert calm.by_peer() == {}


def test_a_state_with_a_destination_off_the_grid_is_dropped():
    checks = _checks()
    assert checks.status("peer", PeerStatus("peer", START, destination=(99, 0))) is None
    ok = PeerStatus("peer", START, destination=(5, 5))
    assert checks.status("peer", ok) is ok
    assert checks.by_peer() == {"peer": {"bad_destination": 1}}


def test_poisoned_cells_over_the_wire_reach_no_map():
    """The attack of the issue: a peer's HistoricData with 1e6, -1e6 (and NaN) temperatures
    inside the grid. Without the checks they are taken as measurements."""
    cells = [_cell(k, value=v, cell=(k % 20, k // 20)) for k, v in
             enumerate([1e6, -1e6, 7.6] * 10)]
    msg = encode_share(GRID, 2, cells=cells)[0]
    nan_item = msg.data[5]                     # a Temperature of the run: NaN on the wire
    nan_item.sample.value = math.nan
    got_open = _sharing(None).receive("peer", msg, 200.0)
    assert {o.value_c for o in got_open.observations} >= {1e6, -1e6}
    checks = _checks()
    got = _sharing(checks).receive("peer", msg, 200.0)
    assert len(got.observations) == 10 and all(7.0 < o.value_c < 8.5 for o in got.observations)
    assert checks.by_peer() == {"peer": {"implausible": 19, "not_finite": 1}}


def test_rejects_counted_before_a_resume_count_on():
    """A resumed actor takes back the rejects its log last reported and goes on counting."""
    from auvsampler.runs.resume import resume_state

    log = [{"k": "mission", "vehicle": "me", "mission_start_posix_s": START,
            "duration_s": 3600.0},
           {"k": "event", "t": 50.0, "what": "peer_rejects",
            "rejects": {"peer": {"not_finite": 3}}},
           {"k": "status", "t": 60.0, "peer_rejects": {"peer": {"not_finite": 3,
                                                                 "outside_grid": 2}}}]
    state = resume_state(log, "me")
    assert state.peer_rejects == {"peer": {"not_finite": 3, "outside_grid": 2}}
    checks = _checks()
    checks.restore(state.peer_rejects)
    assert checks.new_since_report() is None  # already in the log
    packet = SharePacket(cells=[_cell(1, value=math.nan)])
    assert checks.cells("peer", packet, 200.0, START, lambda s, q: None) == []
    assert checks.new_since_report() == {"peer": {"not_finite": 4, "outside_grid": 2}}
