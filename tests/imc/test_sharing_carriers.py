"""One sharing policy over both carriers: a simulated link study carries the actor's bytes."""

from __future__ import annotations

from collections.abc import Callable

import imcpy
import numpy as np
import pytest

from auvsampler.agent.peer_exchange import PeerStatus, SharedCell
from auvsampler.agent.sharing import PeerSharing, ShareCodec
from auvsampler.grid import MissionGrid
from auvsampler.imc.peer_codec import HistoricDataCodec
from auvsampler.imc.share_packets import PacketCodec
from auvsampler.mission.config import CommunicationConfig
from auvsampler.mission.links import LinkModel
from auvsampler.model import Observation
from auvsampler.vehicles.kinematic import InProcessCarrier, SimClock

GRID = MissionGrid(63.47, 7.52, 30, 30, 100.0)
LINK = CommunicationConfig(mode="link", loss_probability=0.3, latency_s=2.0,
                           bytes_per_s=400.0)
NAMES = ("a", "b")


def _study(carrier_kind: str,
           codec: Callable[[MissionGrid, int], ShareCodec] = HistoricDataCodec) -> dict:
    """Both vehicles measure a cell every 20 s and share every 5 s for 20 minutes."""
    clock = SimClock()
    carried: list[int] = []
    received: dict[str, set[str]] = {n: set() for n in NAMES}
    policies: dict[str, PeerSharing] = {}

    def receive(receiver: str, sender: str, message, t_s: float) -> None:
        got = policies[receiver].receive(sender, message, t_s)
        received[receiver].update(o.sample_id for o in got.observations)

    in_process = InProcessCarrier(clock)
    in_process.bind(receive)

    def over_the_wire(sender: str, receiver: str, message, delay_s: float) -> None:
        # what the actor's UDP link does: serialise, send, parse on the other side
        data = imcpy.Packet.serialize(message)
        carried.append(len(data))
        in_process(sender, receiver, imcpy.Packet.deserialize(data), delay_s)

    carrier = in_process if carrier_kind == "in-process" else over_the_wire
    for k, name in enumerate(NAMES):
        peer = NAMES[1 - k]

        def send(to: str, message, delay_s: float, name=name) -> None:
            carrier(name, to, message, delay_s)

        policies[name] = PeerSharing(name, [peer], GRID, 2.5e-5,
                                     LinkModel(LINK, np.random.default_rng([7, k])),
                                     codec(GRID, 0x4100 + k), send)
        policies[name].start_posix_s = 1.8e9
    for step in range(240):
        t = 5.0 * step
        clock.run_until(t)
        for k, name in enumerate(NAMES):
            policy = policies[name]
            if step % 4 == 0:
                seq = step // 4
                cell = (seq % 30, (10 * k + seq // 30) % 30)
                policy.add_own([Observation(cell, 7.0 + 0.01 * seq, 2.5e-5, f"{name}/{seq}",
                                            t, name)])
            lat, lon = GRID.cell_centre_latlon((15, 15 + k))
            policy.share(t, policy.status(t, lat, lon, 0.5, (k, k)))
    clock.run_until(1300.0)
    return {"sent": {n: p.messages_sent for n, p in policies.items()},
            "lost": {n: p.messages_lost for n, p in policies.items()},
            "bytes": {n: p.bytes_sent for n, p in policies.items()},
            "received": received, "carried": carried}


@pytest.mark.parametrize("codec", [PacketCodec, HistoricDataCodec])
def test_a_link_study_counts_the_messages_and_bytes_the_wire_carries(codec):
    # the fast simulator's carrier with its codec (or the actor's) against the actor's wire
    sim, wire = _study("in-process", codec), _study("wire")
    assert sim["sent"] == wire["sent"] and sim["lost"] == wire["lost"]
    assert sim["bytes"] == wire["bytes"]
    # the policy's byte count is what went over the wire, message by message
    assert sum(wire["bytes"].values()) == sum(wire["carried"])
    assert sim["received"] == wire["received"]
    # the lossy link lost some and resends made up for them: each holds all but the newest
    for name, other in (("a", "b"), ("b", "a")):
        assert 0 < sim["lost"][other] < sim["sent"][other]
        assert len(sim["received"][name]) >= 55


def test_the_size_the_policy_counts_is_the_serialised_message():
    codec = HistoricDataCodec(GRID, 0x4100)
    status = PeerStatus("a", 1.8e9, 63.47, 7.52, 0.5, (3, 4), {"b": 12})
    cells = [SharedCell("a", 5 + i, (i, 2), 7.1, 1.8e9 + i) for i in range(3)]
    (message,) = codec.encode(status, cells)
    assert codec.size_bytes(message) == len(imcpy.Packet.serialize(message))
    assert codec.size_bytes(message) > codec.size_bytes(codec.encode(status, [])[0]) + 3 * 19
    back = codec.decode(message)
    assert back.status.destination == (3, 4) and [c.sample_id for c in back.cells] == [
        "a/5", "a/6", "a/7"]
