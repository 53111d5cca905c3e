"""The IMC actor's parts without sockets: sharing codec, exchange, log, clocks, resume."""

from __future__ import annotations

import asyncio
import json
import math
import os
import sys
import threading

import imcpy
import numpy as np
import pytest

from auvsampler.actor.start import mission_start
from auvsampler.agent.peer_exchange import PeerExchange, PeerStatus, SharedCell
from auvsampler.agent.sharing import share_period_s
from auvsampler.grid import MissionGrid
from auvsampler.imc.actor_tasks import WORKER_NICE, ActorTasks
from auvsampler.imc.peer_codec import (
    ShareFormatError,
    decode_share,
    encode_share,
    message_size_bytes,
)
from auvsampler.mission.assembly import build_core, open_mission
from auvsampler.mission.config_parse import mission_from_dict
from auvsampler.mission.ocean_time import OceanTime
from auvsampler.model import Observation
from auvsampler.runs.actor_log import (
    LOG_FORMAT_VERSION,
    SampleLog,
    SampleLogError,
    read_log,
)
from auvsampler.runs.recorder import RunRecorder
from auvsampler.runs.resume import restore_core, resume_state
from auvsampler.runs.writer import RunWriter
from auvsampler.vehicles.imc.timing import MissionClock, SampleTimer

GRID = MissionGrid(63.47, 7.52, 20, 20, 100.0)
T0 = 1_797_000_123.4


def _cells(source: str, seqs, t0: float = T0) -> list[SharedCell]:
    return [SharedCell(source, s, (s % 20, (3 * s) % 20), 7.0 + s / 100.0, t0 + 60.0 * s)
            for s in seqs]


# -- codec ----------------------------------------------------------------------------------
def test_cells_and_state_survive_the_wire_with_their_ids():
    cells = _cells("lauv-simulator-1", [0, 1, 2, 5, 6, 9]) + _cells("other", [3])
    status = PeerStatus("lauv-simulator-1", T0 + 400.0, 63.4712, 7.5189, 0.5, (4, 7),
                        {"lauv-simulator-2": 12, "x": 0})
    msgs = encode_share(GRID, 0x4123, status=status, cells=cells)
    assert len(msgs) == 1
    wire = imcpy.Packet.deserialize(imcpy.Packet.serialize(msgs[0]))
    packet = decode_share(wire, GRID)
    got = {c.sample_id: c for c in packet.cells}
    assert set(got) == {c.sample_id for c in cells}
    for c in cells:
        r = got[c.sample_id]
        assert r.cell == c.cell
        assert r.value_c == pytest.approx(c.value_c, abs=1e-6)
        assert abs(r.time_posix_s - c.time_posix_s) <= 0.5
    st = packet.status
    assert (st.vehicle, st.destination, st.acks) == (status.vehicle, (4, 7), status.acks)
    assert st.lat_deg == pytest.approx(status.lat_deg, abs=2e-5)
    assert st.lon_deg == pytest.approx(status.lon_deg, abs=2e-5)
    assert st.depth_m == pytest.approx(0.5)
    assert all(item.sys_id == 0x4123 for item in wire.data)
    assert wire.base_time % 1024 == 0 and wire.base_time <= T0


def test_a_cell_costs_19_bytes_and_runs_share_one_marker():
    one = message_size_bytes(encode_share(GRID, 1, cells=_cells("a", [0]))[0])
    ten = message_size_bytes(encode_share(GRID, 1, cells=_cells("a", range(10)))[0])
    assert ten - one == 9 * 19
    gap = message_size_bytes(encode_share(GRID, 1, cells=_cells("a", [0, 2]))[0])
    assert gap - one > 19  # a gap in the numbers starts a new run (a marker)


def test_long_spans_and_many_cells_split_into_several_messages():
    spread = [SharedCell("a", k, (1, 1), 7.0, T0 + k * 40_000.0) for k in range(3)]
    assert len(encode_share(GRID, 1, cells=spread)) == 3
    many = encode_share(GRID, 1, cells=[SharedCell("a", k, (k % 20, 0), 7.0, T0)
                                        for k in range(300)])
    assert len(many) == 5  # at most 60 cells (120 items with markers) a message
    ids = [c.sample_id for m in many for c in decode_share(m, GRID).cells]
    assert ids == [f"a/{k}" for k in range(300)]


def test_state_without_position_or_destination():
    st = PeerStatus("v1", T0)
    packet = decode_share(encode_share(GRID, 1, status=st)[0], GRID)
    assert packet.status.lat_deg is None and packet.status.destination is None
    assert packet.cells == []
    far = PeerStatus("v1", T0, 41.18, -8.70)  # thousands of km away: no position sent
    assert decode_share(encode_share(GRID, 1, status=far)[0], GRID).status.lat_deg is None


def test_foreign_items_are_skipped_and_malformed_ones_refused():
    ours = encode_share(GRID, 1, cells=_cells("a", [0, 1]))[0]
    msg = imcpy.HistoricData()
    msg.base_lat, msg.base_lon, msg.base_time = ours.base_lat, ours.base_lon, ours.base_time
    stray = imcpy.HistoricSample()
    stray.sample = imcpy.Temperature()  # no run marker before it: no id, skipped
    msg.data.append(stray)
    for item in ours.data:
        msg.data.append(item)
    packet = decode_share(msg, GRID)
    assert [c.sample_id for c in packet.cells] == ["a/0", "a/1"] and packet.skipped == 1
    bad = encode_share(GRID, 1, cells=_cells("a", [0]))[0]
    bad.data[0].sample.text = "auvsampler-cells a x"
    with pytest.raises(ShareFormatError, match="marker"):
        decode_share(bad, GRID)
    with pytest.raises(ShareFormatError, match="HistoricData"):
        decode_share(imcpy.Temperature(), GRID)
    with pytest.raises(ValueError, match="outside the grid"):
        encode_share(GRID, 1, cells=[SharedCell("a", 0, (20, 0), 7.0, T0)])
    with pytest.raises(ValueError, match="without spaces"):
        encode_share(GRID, 1, status=PeerStatus("bad name", T0))


# -- exchange -------------------------------------------------------------------------------
def test_exchange_resends_what_is_not_acknowledged():
    ex = PeerExchange("a", ["b"], resend_after_s=30.0, max_cells=3)
    ex.add_own(_cells("a", range(5)))
    assert ex.due_cells("b", 0.0) == []  # never heard: it gets states only
    # first word from b: it holds 0 and 1; all it lacks is due at once, in chunks of max_cells
    assert ex.on_status("b", PeerStatus("b", 0.0, acks={"a": 2}), 3.0)
    assert [c.sequence for c in ex.due_cells("b", 4.0)] == [2, 3, 4]
    assert ex.due_cells("b", 5.0) == []
    assert not ex.on_status("b", PeerStatus("b", 0.0, acks={"a": 4}), 6.0)
    assert ex.due_cells("b", 10.0) == []  # 4 went out 6 s ago
    assert [c.sequence for c in ex.due_cells("b", 40.0)] == [4]
    assert ex.unacknowledged("b") == 1
    assert ex.peers["b"].last_sent_s == {("a", 4): 40.0}  # acknowledged times are forgotten
    ex.add_own(_cells("a", range(5, 9)))
    assert [c.sequence for c in ex.due_cells("b", 41.0)] == [5, 6, 7]
    assert [c.sequence for c in ex.due_cells("b", 42.0)] == [8]
    # silent: nothing more; heard again: everything it lacks at once
    assert ex.newly_silent(67.0) == ["b"] and ex.due_cells("b", 80.0) == []
    assert ex.on_status("b", PeerStatus("b", 0.0, acks={"a": 4}), 90.0)
    assert [c.sequence for c in ex.due_cells("b", 90.0)] == [4, 5, 6]
    with pytest.raises(ValueError, match="not a cell of a"):
        ex.add_own(_cells("b", [0]))


def test_exchange_acknowledges_the_gap_free_prefix_and_drops_repeats():
    ex = PeerExchange("a", ["b"])
    fresh = ex.receive("b", _cells("b", [0, 1, 3]) + _cells("a", [0]), 0.0)
    assert [c.sample_id for c in fresh] == ["b/0", "b/1", "b/3"]
    assert ex.acks() == {"b": 2}
    assert ex.receive("b", _cells("b", [3, 1]), 1.0) == []
    ex.receive("b", _cells("b", [2]), 2.0)
    assert ex.acks() == {"b": 4}
    assert ex.peers["b"].cells_received == 4


def test_exchange_reports_silence_once():
    ex = PeerExchange("a", ["b"], silence_s=60.0)
    assert ex.on_status("b", PeerStatus("b", 0.0), 10.0)
    assert ex.newly_silent(50.0) == []
    assert ex.newly_silent(71.0) == ["b"]
    assert ex.newly_silent(200.0) == []
    assert ex.on_status("b", PeerStatus("b", 0.0), 210.0)
    with pytest.raises(ValueError, match="own peer"):
        PeerExchange("a", ["a"])


# -- log ------------------------------------------------------------------------------------
def test_log_survives_a_cut_last_line_and_refuses_garbage(tmp_path):
    path = tmp_path / "agent.log"
    with SampleLog(path) as log:
        log.write("mission", vehicle="v")
        log.write_many([{"k": "sample", "t": 1.0, "value_c": float("nan")}])
    with open(path, "a") as fh:
        fh.write('{"k": "sample", "t": 2')  # a crash mid-line
    with pytest.warns(RuntimeWarning, match="incomplete"):
        records = read_log(path)
    assert [r["k"] for r in records] == ["mission", "sample"]
    assert records[1]["value_c"] is None
    with SampleLog(path, append=True) as log:
        log.write("end")
    assert [r["k"] for r in read_log(path)] == ["mission", "sample", "end"]
    log.write("late")  # closed: dropped, as after a crash
    assert len(read_log(path)) == 3
    with pytest.raises(SampleLogError, match="exists"):
        SampleLog(path)
    path.write_text('{"k": "a"}\nnot json\n{"k": "b"}\n')
    with pytest.raises(SampleLogError, match="line 2"):
        read_log(path)


def test_a_log_of_a_newer_format_is_refused_with_its_version(tmp_path):
    """The mission record says the log's format: this one's (and a log written before it said
    one) reads, a newer one is refused in one line rather than misread."""
    path = tmp_path / "agent.log"
    for version in (None, LOG_FORMAT_VERSION):
        path.write_text(json.dumps({"k": "mission", "vehicle": "v", "version": version}) + "\n")
        assert read_log(path)[0]["vehicle"] == "v"
    path.write_text(json.dumps({"k": "mission", "version": LOG_FORMAT_VERSION + 1}) + "\n")
    with pytest.raises(SampleLogError, match=f"agent.log line 1: written in format "
                                             f"{LOG_FORMAT_VERSION + 1}, newer"):
        read_log(path)


# -- clocks ---------------------------------------------------------------------------------
def test_mission_clock_never_goes_back():
    clock = MissionClock(1000.0)
    assert clock.mission_s(1000.0) == 0.0
    assert clock.mission_s(1100.0) == 100.0
    assert clock.mission_s(500.0) == 100.0  # the vehicle rebooted: its clock restarted
    assert clock.mission_s(530.0) == pytest.approx(130.0)
    resumed = MissionClock(1000.0, floor_s=300.0)
    assert resumed.mission_s(1500.0) == 500.0  # downtime counts
    restarted = MissionClock(1000.0, floor_s=300.0)
    assert restarted.mission_s(1100.0) == 300.0  # a vehicle clock behind the log: carry on
    assert restarted.mission_s(1110.0) == pytest.approx(310.0)


def test_sample_timer_interpolates_between_sparse_fixes():
    timer = SampleTimer(1.0)
    assert [p.time_s for p in timer.fix(10.0, 63.0, 7.0)] == [10.0]
    pts = timer.fix(15.0, 63.00005, 7.0)  # 5 s later, 5.6 m north
    assert [p.time_s for p in pts] == [11.0, 12.0, 13.0, 14.0, 15.0]
    assert pts[1].lat_deg == pytest.approx(63.00002)
    assert timer.fix(15.0, 63.00005, 7.0) == []  # a repeated fix
    assert timer.fix(120.0, 63.0001, 7.0) == [timer._last]  # a gap: no invented positions
    assert timer.fix(121.0, 64.0, 7.0) == [timer._last]  # a jump (placed): none either
    resumed = SampleTimer(1.0, next_s=50.0)
    assert [p.time_s for p in resumed.fix(49.5, 63.0, 7.0)] == []
    assert [p.time_s for p in resumed.fix(51.5, 63.0, 7.0)] == [50.0, 51.0]


def test_a_fast_vehicle_clock_keeps_every_sample_across_a_busy_second():
    """At 50 x real time, a second without positions (the machine busy) is 50 s of vehicle
    time: its samples are interpolated, not lost; a jump is still not bridged."""
    setup = open_mission(_mission())
    vsettings = setup.vehicle("v1")
    timer = mission_start(setup, vsettings, None, 1000.0, 1.2, clock_rate=50.0).timer
    assert [p.time_s for p in timer.fix(0.0, 63.0, 7.0)] == [0.0]
    pts = timer.fix(60.0, 63.0006, 7.0)  # 60 s later, 67 m north
    assert [p.time_s for p in pts] == [float(t) for t in range(1, 61)]
    assert timer.fix(61.0, 64.0, 7.0) == [timer._last]
    real_time = mission_start(setup, vsettings, None, 1000.0, 1.2).timer
    real_time.fix(0.0, 63.0, 7.0)
    assert len(real_time.fix(60.0, 63.0006, 7.0)) == 1


# -- mission set-up and resume --------------------------------------------------------------
def _mission(**top):
    raw = {"name": "unit", "duration_h": 1.0, "seed": 3,
           "grid": {"nx": 12, "ny": 12, "cell_size_m": 200.0},
           "truth": {"sampling": "evolving"},
           "vehicles": [{"name": "v1", "start_cell": [0, 0]},
                        {"name": "v2", "start_cell": [0, 11]}], **top}
    return mission_from_dict(raw)


def test_a_fleet_start_time_is_where_every_mission_clock_counts_from():
    import asyncio
    from types import SimpleNamespace

    from auvsampler.actor.start import mission_start, wait_for_start

    vm = open_mission(_mission())
    v1 = vm.vehicle("v1")
    on_time = mission_start(vm, v1, None, 5000.0, 1.6, start_posix_s=5000.0)
    late = mission_start(vm, v1, None, 5030.0, 1.6, start_posix_s=5000.0)
    alone = mission_start(vm, v1, None, 5030.0, 1.6)
    assert on_time.clock.start_posix_s == late.clock.start_posix_s == 5000.0
    assert (on_time.t_s, late.t_s, alone.t_s) == (0.0, 30.0, 0.0)
    link = SimpleNamespace(position=SimpleNamespace(time_s=4990.0))

    async def clock_runs() -> None:
        await asyncio.sleep(0.05)
        link.position.time_s = 5001.0

    async def both() -> tuple[bool, bool]:
        waiting = asyncio.gather(wait_for_start(link, 5000.0, lambda: False), clock_runs())
        started = (await waiting)[0]
        return started, await wait_for_start(link, 6000.0, lambda: True)

    assert asyncio.run(both()) == (True, False)


def test_ocean_time_follows_the_truth_config():
    vm = open_mission(_mission())
    ot = OceanTime(vm)
    t0 = float(vm.field.time_posix_s[0])
    assert ot(np.array([0.0, 600.0])).tolist() == [t0, t0 + 600.0]
    assert not ot.clamped(3600.0) and ot.clamped(3 * 3600.0)
    static = OceanTime(open_mission(_mission(truth={"time": "last"})))
    assert static(np.array([0.0, 5000.0])).tolist() == [static.truth_time_posix_s] * 2


def _drive(grid, start_s: float, n: int, cells) -> list[tuple]:
    """n samples, one a second, 40 in each cell centre in turn."""
    rows = []
    for k in range(n):
        cell = cells[min(k // 40, len(cells) - 1)]
        lat, lon = grid.cell_centre_latlon(cell)
        rows.append((start_s + k, lat, lon, 7.0 + 0.01 * k))
    return rows


def test_resume_rebuilds_the_core_from_its_log(tmp_path):
    vm = open_mission(_mission())
    log = SampleLog(tmp_path / "agent-v1.log")
    writer = RunWriter(tmp_path / "run")
    rec = RunRecorder(writer, vm.grid, "v1", 0.5, log)
    core = build_core(vm, vm.vehicle("v1"), on_cell=rec.own_cell, on_decision=rec.decision)
    log.write("mission", vehicle="v1", mission_start_posix_s=T0, duration_s=3600.0)
    wp = core.start(0.0)
    log.write("waypoint", t=0.0, event="set", cell=list(wp.cell))
    path = [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2)]
    rows = _drive(vm.grid, 0.0, 190, path)  # ends inside (2, 2): an open cell
    t, lat, lon, val = (np.array(c) for c in zip(*rows, strict=True))
    rec.samples(t, lat, lon, val)
    core.add_samples(t, lat, lon, val)
    core.add_position(0.0, lat[0], lon[0])
    core.add_position(189.0, lat[-1], lon[-1])
    rec.track(189.0, lat[-1], lon[-1], core.stats.distance_m)
    peer = [Observation((5, 5), 7.3, 2.5e-5, "v2/0", 50.0, "v2")]
    core.merge_peer_observations(peer, peer="v2")
    rec.peer_cells(peer, 60.0)
    log.close()
    writer.close()

    state = resume_state(read_log(tmp_path / "agent-v1.log"), "v1")
    assert state.pending_waypoint == wp.cell
    assert state.next_sequence == core.next_sequence
    cells_before = []
    core2 = build_core(vm, vm.vehicle("v1"), on_cell=cells_before.append,
                       first_waypoint=state.pending_waypoint,
                       first_sequence=state.next_sequence)
    reopened = restore_core(core2, state)
    assert len(reopened) == 30 and not cells_before  # the open cell: 30 samples, still open
    ids1 = sorted(o.sample_id for o in core.model.observations)
    ids2 = sorted(o.sample_id for o in core2.model.observations)
    assert ids1 == ids2 and len(set(ids2)) == len(ids2)
    assert np.array_equal(core.visited, core2.visited)
    assert np.allclose(core.model.mean_grid(), core2.model.mean_grid(), equal_nan=True)
    for key in ("samples", "own_cells", "peer_cells_received", "distance_m"):
        assert getattr(core2.stats, key) == pytest.approx(getattr(core.stats, key)), key
    [a], [b] = core.close_cell(), core2.close_cell()
    assert a.observation == b.observation and a.n_samples == b.n_samples == 30
    with pytest.raises(ValueError, match="v2"):
        resume_state(read_log(tmp_path / "agent-v1.log"), "v2")
    assert math.isfinite(state.last_time_s) and state.last_time_s == 189.0


def test_state_messages_keep_within_a_thin_link():
    def period(comm: dict) -> float:
        c = _mission(communication=comm).communication
        return share_period_s(c.mode, c.surfacing_interval_s, c.bytes_per_s)

    assert period({"mode": "perfect"}) == 5.0
    assert period({"mode": "link", "surfacing_interval_s": 900.0}) == 900.0
    assert period({"mode": "link", "bytes_per_s": 10.0}) == pytest.approx(52.0)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread priority: Linux")
def test_the_worker_thread_yields_to_the_event_loop():
    tasks = ActorTasks("unit", on_exception=lambda **kw: None)

    async def body():
        loop = asyncio.get_running_loop()
        here = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
        worker = await tasks.run_blocking(
            loop, lambda: os.getpriority(os.PRIO_PROCESS, threading.get_native_id()))
        assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == here
        return here, worker

    try:
        here, worker = asyncio.run(body())
    finally:
        tasks.shutdown_worker()
    assert worker == min(here + WORKER_NICE, 19)


def test_no_sample_is_made_up_for_a_vehicle_that_was_silent():
    """Across a vehicle's silence (it rebooted) no position is interpolated: sampling takes up
    at the first fix after it."""
    timer = SampleTimer(1.0)
    assert [p.time_s for p in timer.fix(10.0, 63.47, 7.52)] == [10.0]
    assert len(timer.fix(25.0, 63.4701, 7.52)) == 15   # a quiet stretch under 30 s: filled
    timer.forget()
    assert [p.time_s for p in timer.fix(45.0, 63.4702, 7.52)] == [45.0]
    assert [p.time_s for p in timer.fix(47.0, 63.4702, 7.5201)] == [46.0, 47.0]
