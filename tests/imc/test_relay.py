"""Relay: cells reach vehicles out of their source's range through others, once each, at little
cost where every vehicle hears every other, and the fleet's maps agree once links return."""

from __future__ import annotations

import numpy as np
import pytest

from auvsampler.agent.core import DecisionCore
from auvsampler.agent.peer_exchange import PeerExchange, PeerStatus, SharedCell
from auvsampler.agent.sharing import PeerSharing
from auvsampler.drive.simulated import Simulation, run_mission
from auvsampler.grid import MissionGrid
from auvsampler.imc.share_packets import PacketCodec
from auvsampler.mission.config import CommunicationConfig
from auvsampler.mission.links import LinkModel
from auvsampler.mission.scenarios import load_scenario
from auvsampler.model import Observation
from auvsampler.runs.reader import RunFolder
from auvsampler.vehicles.kinematic import InProcessCarrier, SimClock

GRID = MissionGrid(63.47, 7.52, 90, 10, 100.0)
T0 = 1.8e9
CHAIN = ("a", "b", "c", "d")


def _cells(source: str, seqs, t: float = T0) -> list[SharedCell]:
    return [SharedCell(source, s, (s % 90, 1), 7.0 + s / 100, t + s) for s in seqs]


# -- the policy ------------------------------------------------------------------------------
def test_relayed_cells_wait_come_after_own_and_are_timed_per_peer_source_and_sequence():
    ex = PeerExchange("b", ["a", "c"], max_cells=4, resend_after_s=30.0, relay_after_s=15.0)
    ex.receive("a", _cells("a", range(3)), 0.0)
    for peer in ("a", "c"):
        ex.on_status(peer, PeerStatus(peer, T0), 1.0)
    assert ex.due_cells("c", 10.0) == []  # held 10 s: c may still get them from a
    ex.add_own(_cells("b", range(2)))
    got = ex.due_cells("c", 16.0)
    assert [c.sample_id for c in got] == ["b/0", "b/1", "a/0", "a/1"]  # own first
    assert [c.sample_id for c in ex.due_cells("c", 17.0)] == ["a/2"]
    assert ex.due_cells("c", 20.0) == []
    assert [c.sample_id for c in ex.due_cells("a", 20.0)] == ["b/0", "b/1"]  # not a's own
    # c holds a/0 and b/0: only what it lacks goes again, 30 s after it last went
    ex.on_status("c", PeerStatus("c", T0, acks={"a": 1, "b": 1}), 25.0)
    assert set(ex.peers["c"].last_sent_s) == {("b", 1), ("a", 1), ("a", 2)}
    assert ex.due_cells("c", 40.0) == []
    assert [c.sample_id for c in ex.due_cells("c", 47.0)] == ["b/1", "a/1", "a/2"]
    # without relay only own cells go
    plain = PeerExchange("b", ["c"], max_cells=4)
    plain.receive("a", _cells("a", range(3)), 0.0)
    plain.on_status("c", PeerStatus("c", T0), 1.0)
    assert plain.due_cells("c", 100.0) == []


def test_relay_takes_turns_between_sources_within_the_budget():
    ex = PeerExchange("d", ["e"], max_cells=4, relay_after_s=0.0)
    ex.receive("a", _cells("a", range(5)), 0.0)
    ex.receive("b", _cells("b", range(5)), 0.0)
    ex.on_status("e", PeerStatus("e", T0, acks={"a": 3}), 0.0)
    assert [c.sample_id for c in ex.due_cells("e", 1.0)] == ["a/3", "b/0", "a/4", "b/1"]
    ex.receive("a", _cells("a", [10**12]), 2.0)  # a wild number costs no loop to it
    assert [c.sample_id for c in ex.due_cells("e", 3.0)] == ["a/1000000000000", "b/2", "b/3",
                                                            "b/4"]


def test_a_cell_arriving_directly_and_by_relay_is_assimilated_once():
    link = LinkModel(CommunicationConfig(mode="perfect"), np.random.default_rng(0))
    sent: list = []
    senders = {name: PeerSharing(name, ["d"], GRID, 1e-4, link, PacketCodec(GRID, k),
                                 lambda peer, msg, delay: sent.append(msg),
                                 relay_after_s=0.0)
               for k, name in enumerate(("a", "c"))}
    d = PeerSharing("d", ["a", "c"], GRID, 1e-4, link, PacketCodec(GRID, 9),
                    lambda peer, msg, delay: None)
    cell = Observation((3, 1), 7.2, 1e-4, "a/0", 5.0, "a")
    senders["a"].add_own([cell])
    senders["c"].add_received("a", [cell])  # c got it from a before
    for sharing in senders.values():
        sharing.exchange.on_status("d", d.status(0.0, None, None, 0.5, None), 0.0)
        sharing.share(10.0, sharing.status(10.0, None, None, 0.5, None))
    direct, relayed = (d.receive(name, msg, 10.0) for name, msg in zip("ac", sent, strict=True))
    assert [o.sample_id for o in direct.observations] == ["a/0"]
    assert relayed.observations == [] and relayed.status is not None
    core = DecisionCore(name="d", grid=GRID, model=_Model(), planner=None, depth_m=0.5,
                        speed_m_s=1.6, noise_var_c2=1e-4, start_cell=(0, 0), route=[(1, 1)])
    assert core.merge_peer_observations(direct.observations, peer="a") == 1
    assert core.merge_peer_observations([cell], peer="c") == 0


class _Model:
    def __init__(self) -> None:
        self.observations: list[Observation] = []

    def assimilate(self, obs) -> None:
        self.observations.extend(obs)


def _static_chain(relay: bool, minutes: float = 20.0) -> tuple[dict[str, list[str]], int]:
    """Four vehicles 2.5 km apart on a line, range 3 km, loss 0.2: each hears its neighbours
    only. Vehicle a closes a cell every 20 s; all share every 5 s. Returns the ids each
    received (in order, repeats included) and a's cells."""
    comm = CommunicationConfig(mode="link", range_m=3000.0, loss_probability=0.2,
                               latency_s=2.0, bytes_per_s=400.0)
    clock = SimClock()
    carrier = InProcessCarrier(clock)
    where = {n: GRID.cell_centre_latlon((5 + 25 * k, 5)) for k, n in enumerate(CHAIN)}
    got: dict[str, list[str]] = {n: [] for n in CHAIN}
    policies: dict[str, PeerSharing] = {}

    def receive(receiver: str, sender: str, message, t_s: float) -> None:
        r = policies[receiver].receive(sender, message, t_s, where[receiver])
        got[receiver].extend(o.sample_id for o in r.observations)

    carrier.bind(receive)
    for k, name in enumerate(CHAIN):
        policies[name] = PeerSharing(
            name, [p for p in CHAIN if p != name], GRID, 1e-4,
            LinkModel(comm, np.random.default_rng([3, k])), PacketCodec(GRID, k),
            lambda peer, msg, delay, name=name: carrier(name, peer, msg, delay),
            relay_after_s=17.0 if relay else None)
        policies[name].start_posix_s = T0
    steps = int(minutes * 12)
    for step in range(steps):
        t = 5.0 * step
        clock.run_until(t)
        if step % 4 == 0:
            policies["a"].add_own([Observation((step // 4 % 90, 2), 7.0, 1e-4,
                                               f"a/{step // 4}", t, "a")])
        for name, policy in policies.items():
            policy.share(t, policy.status(t, *where[name], 0.5, None))
    clock.run_until(5.0 * steps)
    return got, steps // 4


def test_every_cell_of_the_chains_first_vehicle_reaches_the_last_once():
    got, made = _static_chain(relay=True)
    settled = {f"a/{k}" for k in range(made - 12)}  # closed 4 min before the end
    for name in "bcd":
        assert settled <= set(got[name]), name
        assert len(got[name]) == len(set(got[name])), f"{name} took a cell twice"
    alone, _ = _static_chain(relay=False)
    assert settled <= set(alone["b"]) and not alone["c"] and not alone["d"]


# -- the fast simulator, four vehicles ------------------------------------------------------
def _fleet(minutes: float, range_m: float, relay: bool):
    mission = load_scenario("fleet-of-four").with_overrides(duration_h=minutes / 60.0)
    mission = mission.with_setting("communication.range_m", range_m)
    return mission.with_setting("communication.relay", relay)


def test_a_chain_of_four_holds_every_cell_once_with_relay_and_not_without(tmp_path):
    names = [v.name for v in load_scenario("fleet-of-four").vehicles]
    held = {}
    for relay in (True, False):
        run_mission(_fleet(20.0, 3000.0, relay), tmp_path / str(relay))
        cells = RunFolder.load(tmp_path / str(relay)).cells
        pairs = list(zip(cells["holder"], cells["sample_id"], strict=True))
        assert len(pairs) == len(set(pairs)), "a map took a cell twice"
        first = cells.where((cells["vehicle"] == names[0]) & (cells["holder"] == names[0]))
        settled = set(first["sample_id"][first["time_s"] < 15 * 60.0])
        held[relay] = {n: set(cells["sample_id"][cells["holder"] == n]) & settled
                       for n in names}
        vias = set(cells["via"][(cells["holder"] == names[3]) & (cells["vehicle"] == names[0])])
        assert vias <= {names[2]}  # out of range of the first: only through the third
    assert len(held[True][names[0]]) >= 5
    assert all(held[True][n] == held[True][names[0]] for n in names)
    assert held[False][names[1]] == held[True][names[0]] and not held[False][names[3]]


def test_relay_adds_little_traffic_where_every_vehicle_hears_every_other():
    on = run_mission(_fleet(20.0, float("inf"), True)).summary
    off = run_mission(_fleet(20.0, float("inf"), False)).summary
    # measured: +0.4 % (the cells relayed to fill losses before their sources resend them)
    assert on["message_bytes_sent"] < 1.02 * off["message_bytes_sent"]
    assert on["mae_final"] == pytest.approx(off["mae_final"], rel=0.05)


def test_after_a_partition_heals_every_onboard_map_holds_the_combined_maps_cells():
    # 2.5 km: the chain breaks and joins again during the mission; after it the vehicles stay
    # where they stopped, 2.5 km apart, and the links return with a 3 km range: a chain again
    sim = Simulation(_fleet(40.0, 2500.0, True))
    sim._assemble()
    runner, clock, end = sim.runner, sim.clock, sim.setup.duration_s
    runner.begin(0.0)
    clock.run_until(end)
    sim._advance(list(sim.vehicles), end)
    runner.finish(end)
    clock.run_due()
    combined = {o.sample_id for r in runner.runners.values() for o in r.core.model.observations
                if o.source == r.name}
    short = {n: combined - {o.sample_id for o in r.core.model.observations}
             for n, r in runner.runners.items()}
    assert any(short.values()), "the partition cost nothing: not a test of healing"
    heal = CommunicationConfig(mode="link", range_m=3000.0, loss_probability=0.2,
                               latency_s=2.0, bytes_per_s=400.0)
    for k, r in enumerate(runner.runners.values()):
        r.sharing.set_link_model(LinkModel(heal, np.random.default_rng([5, k])))
    t = end
    while t < end + 1200.0:
        t += runner.share_period_s
        clock.run_until(t)
        for r in runner.runners.values():
            r.share_tick(t)
    clock.run_until(t + 60.0)
    for name, r in runner.runners.items():
        ids = [o.sample_id for o in r.core.model.observations]
        assert set(ids) == combined, name
        assert len(ids) == len(set(ids)), name
