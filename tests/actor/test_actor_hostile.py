"""An actor driving its mission while something on the network claims to be its peer.

One actor (lauv-simulator-1, whose peer is lauv-simulator-2) drives a vehicle-sim at 50x; a
UDP socket announces itself as lauv-simulator-2's actor and sends (1) the issue's poisoning,
600 cells of 1e6, -1e6 and NaN C inside the grid, and (2) a fuzz of more than 10 000
datagrams. The actor keeps driving and sampling, refuses what fails its checks (counted per
reason in its summary and log) and its map is the one its logged inputs make.
Run inside a private network namespace (see the brief of the tests: ``unshare -n``).
"""

from __future__ import annotations

import math
import random
import time
from pathlib import Path

import imcpy
import numpy as np
from hostile_support import SPOOF_IMC_ID, Spoofer, cells_message, poison
from test_actor_e2e import (  # noqa: F401 - fixtures
    ActorThread,
    events,
    field,
    mission,
    ocean,
    records,
    sims,
    wait_for,
)

from auvsampler.actor.settings import ActorSettings, log_file
from auvsampler.agent.peer_checks import CLOCK_SLACK_WALL_S
from auvsampler.agent.peer_exchange import PeerStatus
from auvsampler.drive.replay import logged_decisions, replay

NAME, PEER = "lauv-simulator-1", "lauv-simulator-2"


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 1e6


def _start(mission, out: Path, fleet, ocean_port: int) -> ActorThread:  # noqa: F811
    settings = ActorSettings(mission=mission, vehicle=NAME, out_dir=out / NAME,
                             ocean_port=ocean_port, place=True, peers=(PEER,),
                             duration_s=0.3 * 3600)
    return ActorThread(settings, fleet.sims[NAME])


def _wait_running(at: ActorThread, spoofer: Spoofer) -> list[int]:
    ports = [at.actor.discovery_port, at.actor.link.imc_port]
    deadline = time.monotonic() + 60
    while not (at.actor.mission_time_s > 30
               and at.actor.carrier.peer_of(SPOOF_IMC_ID) == PEER):
        assert time.monotonic() < deadline, "the actor did not take the spoofer for its peer"
        spoofer.announce(ports)
        time.sleep(0.1)
    return ports


def _now_posix(at: ActorThread) -> float:
    return at.actor.mission_clock.start_posix_s + at.actor.mission_time_s


def _check_driven(at: ActorThread, summary: dict, out: Path) -> None:
    assert at.error is None, at.error
    pv = summary["per_vehicle"][NAME]
    assert pv["stop_reason"] in ("mission time over", "distance budget spent")
    assert pv["waypoints_reached"] >= 6 and pv["samples"] >= 900, pv
    assert math.isfinite(summary["mae_final"])
    assert events(out, NAME, "peer_rejects")


def test_a_spoofed_peer_with_absurd_cells_poisons_nothing(tmp_path, mission, ocean, sims):  # noqa: F811
    fleet = sims([NAME])
    out = tmp_path / "runs"
    at = _start(mission, out, fleet, ocean.address[1])
    spoofer = Spoofer(PEER)
    try:
        ports = _wait_running(at, spoofer)
        for msg in poison(at.actor.setup.grid, PEER, 600, _now_posix(at) - 5.0):
            spoofer.send(msg, ports[1])
    finally:
        summary = at.join()
        spoofer.close()
    _check_driven(at, summary, out)
    assert summary["mae_final"] < summary["mae_prior"]
    rejects = summary["per_vehicle"][NAME]["peer_rejects"]
    # (numbers higher than a vehicle can have closed by then fail on that first)
    assert set(rejects) == {PEER} and sum(rejects[PEER].values()) == 600
    assert set(rejects[PEER]) <= {"implausible", "not_finite", "implausible_sequence"}
    assert all(o.source == NAME for o in at.actor.core.model.observations)
    assert summary["peer_cells_by_source"] == {}


def _absurd(msg: imcpy.Message, rng: random.Random) -> imcpy.Message:
    """``msg`` with every number it has set to something no system would send."""
    for name in dir(msg):
        if name.startswith("_") or name in ("src", "dst", "src_ent", "dst_ent", "timestamp"):
            continue
        try:
            value = getattr(msg, name)
        except Exception:  # noqa: BLE001 - a binding's property without a getter
            continue
        choices: list = []
        if isinstance(value, float):
            choices = [math.nan, math.inf, -math.inf, 1e9, -1e9, 0.0]
        elif isinstance(value, int) and not isinstance(value, bool):
            choices = [0, 1, 255, 65535, 2**31 - 1]
        elif isinstance(value, str):
            choices = ["", "x" * 2000, "auvsampler-state x dest=9999,9999 ack=a:-1",
                       "auvsampler-cells lauv-simulator-2 99999999999"]
        for choice in rng.sample(choices, len(choices)):
            try:
                setattr(msg, name, choice)
                break
            except (AttributeError, TypeError, ValueError, OverflowError):
                continue
    return msg


def _message_types() -> list[type]:
    out = []
    for name in dir(imcpy):
        cls = getattr(imcpy, name)
        if isinstance(cls, type) and issubclass(cls, imcpy.Message) and cls is not imcpy.Message:
            try:
                imcpy.Packet.serialize(cls())
            except Exception:  # noqa: BLE001 - abstract or not serialisable alone
                continue
            out.append(cls)
    return out


def _fuzz(grid, now_posix: float, rng: random.Random, plausible: list[tuple[str, float]],
          future_posix_s: float) -> list[bytes | imcpy.Message]:
    """More than 10 000 packets: random bytes, truncated and corrupt frames, every message type
    with absurd fields, cells off the grid, NaN and 1e9 values, a peer's id with wrong values
    (plausible ones: they pass, and are listed in ``plausible``), cells timed before the
    mission and at ``future_posix_s`` (beyond the receiver's clock and its slack),
    states with absurd content and a flood of repeats at far more than the link carries."""
    good = imcpy.Packet.serialize(cells_message(grid, PEER, 0, [7.5] * 20, now_posix))
    out: list[bytes | imcpy.Message] = []
    out += [rng.randbytes(rng.randint(1, 3000)) for _ in range(2000)]
    out += [good[:rng.randint(0, len(good) - 1)] for _ in range(1000)]
    for _ in range(1000):
        b = bytearray(good)
        for _ in range(rng.randint(1, 8)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        out.append(bytes(b))
    types = _message_types()
    out += [_absurd(rng.choice(types)(), rng) for _ in range(2500)]
    sea = [tuple(int(v) for v in c) for c in np.argwhere(~grid.land)]
    # sequence numbers a vehicle can have reached by then: the flood's 0-19, the plausible
    # ones 20-69, the rest 70-129 (refused, so never held)
    for k in range(800):
        kind, seq = k % 4, 70 + k % 60
        if kind == 0:      # off the grid
            out.append(cells_message(grid, PEER, seq, [7.5] * 5, now_posix,
                                     north_offset_m=rng.choice([-30000, 5000, 30000])))
        elif kind == 1:
            out.append(cells_message(grid, PEER, seq, [math.nan, 1e9, -1e9, math.inf, 1e6],
                                     now_posix))
        elif kind == 2:    # times before the mission and in the future
            out.append(cells_message(grid, PEER, seq, [7.5], now_posix - 86400.0))
            out.append(cells_message(grid, PEER, seq, [7.5], future_posix_s))
        else:              # states with a destination off the grid
            out.append(cells_message(grid, PEER, seq, [], now_posix,
                                     status=PeerStatus(PEER, now_posix, destination=(5000, 7),
                                                       acks={NAME: 10**9})))
    first: list[bytes | imcpy.Message] = []
    for k in range(50):    # wrong but plausible values of the peer: these pass
        seq = 20 + k
        value = 10.5 + 0.01 * k
        first.append(cells_message(grid, PEER, seq, [value], now_posix, cells=[sea[k]]))
        plausible.append((f"{PEER}/{seq}", value))
    for k in range(50):    # and the same ids again with other content
        first.append(cells_message(grid, PEER, 20 + k, [11.5], now_posix, cells=[sea[k]]))
    flood = cells_message(grid, PEER, 0, [7.5] * 20, now_posix, cells=sea[:20])
    out += [flood] * 3000  # ids 0-19 again and again: far more cells than the link carries
    rng.shuffle(out)
    return first + out  # the plausible ones first, so that the flood cannot crowd them out


def test_the_actor_keeps_driving_through_a_fuzz_of_its_imc_input(  # noqa: F811
        tmp_path, mission, ocean, sims, caplog):  # noqa: F811
    caplog.set_level("WARNING")
    fleet = sims([NAME])
    out = tmp_path / "runs"
    at = _start(mission, out, fleet, ocean.address[1])
    spoofer = Spoofer(PEER)
    rng = random.Random(28)
    plausible: list[tuple[str, float]] = []
    try:
        ports = _wait_running(at, spoofer)
        checks = at.actor.runner.runners[NAME].sharing.checks
        # the slack is 600 wall seconds: 600 times the simulator's speed factor of its clock
        assert checks.clock_slack_s > 10 * CLOCK_SLACK_WALL_S
        # the last second the mission's window allows, beyond the receiver's clock and its
        # slack for the whole mission however long the sending takes (at the simulator's
        # speed a wall second is many of the vehicle's)
        future_posix_s = (at.actor.mission_clock.start_posix_s + at.actor.setup.duration_s
                          + checks.clock_slack_s - 1.0)
        packets = _fuzz(at.actor.setup.grid, _now_posix(at) - 5.0, rng, plausible,
                        future_posix_s)
        assert len(packets) >= 10_000
        rss0 = _rss_mb()
        peak = rss0
        for k, p in enumerate(packets):
            if k % 200 == 0:
                spoofer.announce(ports)
                peak = max(peak, _rss_mb())
                time.sleep(0.02)   # about 10 000 packets a second of wall time
            if isinstance(p, bytes):
                spoofer.send_bytes(p, ports[k % 2])
            else:
                spoofer.send(p, ports[1])
        print(f"\nfuzz: {len(packets)} packets sent; test process RSS {rss0:.0f} MB before, "
              f"{peak:.0f} MB at most during")
    finally:
        summary = at.join(180)
        spoofer.close()
    _check_driven(at, summary, out)
    # no traceback: nothing of it reached a handler that could not take it
    assert not [r for r in caplog.records if r.levelname == "ERROR"], caplog.text[-2000:]
    rejects = summary["per_vehicle"][NAME]["peer_rejects"][PEER]
    print("rejects:", rejects)
    assert {"outside_grid", "implausible", "not_finite", "time_outside_mission",
            "time_in_future", "id_reused", "bad_destination"} <= set(rejects)
    assert rejects.get("rate_limited", 0) + rejects.get("queue_full", 0) > 0
    assert peak - rss0 < 200.0
    # what reached the map of the peer's: only cells that passed, with the values sent
    sent_ok = dict(plausible) | {f"{PEER}/{s}": 7.5 for s in range(20)}
    theirs = {o.sample_id: o.value_c for o in at.actor.core.model.observations
              if o.source != NAME}
    assert set(theirs) <= set(sent_ok)
    assert all(abs(v - sent_ok[i]) < 1e-4 for i, v in theirs.items())
    # and the map is the one the logged inputs (own samples, the cells that passed) make
    log = log_file(out / NAME, NAME)
    core, decisions = replay(mission, log, NAME)
    assert decisions == logged_decisions(log)
    core.close_cell()
    np.testing.assert_allclose(core.model.mean_grid(), at.actor.core.model.mean_grid(),
                               atol=1e-9, equal_nan=True)
    logged = {r["id"] for r in records(out, NAME, "peer_cell")}
    assert logged == set(theirs)


