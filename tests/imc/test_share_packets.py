"""The in-process sharing messages are the HistoricData messages: same split, sizes and content."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import imcpy
import pytest

from auvsampler.agent.peer_exchange import PeerStatus, SharedCell, ShareFormatError
from auvsampler.grid import MissionGrid
from auvsampler.imc.peer_codec import MAX_ITEMS_PER_MESSAGE, HistoricDataCodec
from auvsampler.imc.share_packets import PacketCodec, PacketMessage

T0 = 1.8e9 + 333.3
GRIDS = (
    MissionGrid(63.47, 7.52, 200, 150, 37.0, depths_m=(0.5, 3.0, 10.0)),
    MissionGrid(-33.9, 151.3, 40, 30, 1.3),  # small cells: rounded offsets may change cells
    MissionGrid(63.47, 179.9, 150, 20, 500.0, depths_m=(2.0, 4.0)),  # edge cells: too far
)
SOURCES = ("a", "b", "c-2", "auv-3")


def _cells(rng: random.Random, grid: MissionGrid) -> list[SharedCell]:
    """Runs of several sources with gaps, over ~12 h, on any layer, in random order, half the
    time with their sample counts; now and then on any cell, else on cells less than 30 km
    east or west of the centre."""
    half = min(grid.nx / 2.0, 30000.0 / grid.cell_size_m)
    low, high = math.ceil(grid.nx / 2.0 - half), math.floor(grid.nx / 2.0 + half) - 1
    if rng.random() < 0.1:
        low, high = 0, grid.nx - 1
    cells = []
    counted = rng.random() < 0.5
    for source in rng.sample(SOURCES, rng.randint(0, len(SOURCES))):
        seq = rng.randint(0, 50)
        for _ in range(rng.randint(0, 80)):
            seq += 1 if rng.random() < 0.8 else rng.randint(2, 5)
            cells.append(SharedCell(source, seq, (rng.randint(low, high), rng.randrange(grid.ny)),
                                    rng.uniform(-2.0, 20.0), T0 + rng.uniform(-3000.0, 40000.0),
                                    rng.randrange(grid.n_layers),
                                    rng.randint(1, 300) if counted else 0))
    rng.shuffle(cells)
    return cells


def _status(rng: random.Random, grid: MissionGrid) -> PeerStatus | None:
    """A state with or without a position (near the base or too far from it), destination and
    acknowledgements of several sources; sometimes none."""
    kind = rng.random()
    if kind < 0.15:
        return None
    lat: float | None = None
    lon: float | None = None
    if kind < 0.4:
        lat, lon = grid.centre_lat_deg + rng.uniform(-0.6, 0.6), \
            grid.centre_lon_deg + rng.uniform(-0.6, 0.6)
    elif kind < 0.85:
        la, lo = grid.east_north_m_to_latlon(rng.uniform(-3000.0, 3000.0),
                                             rng.uniform(-2500.0, 2500.0))
        lat, lon = float(la), float(lo)
    destination = None if rng.random() < 0.3 else (rng.randrange(grid.nx), rng.randrange(grid.ny))
    acks = {s: rng.randint(0, 500) for s in rng.sample(SOURCES, rng.randint(0, len(SOURCES)))}
    return PeerStatus("veh-1", T0 + rng.uniform(-3000.0, 40000.0), lat, lon,
                      rng.uniform(0.0, 40.0), destination, acks)


def _same_floats(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def _assert_same_content(packet: PacketMessage, wire: imcpy.HistoricData) -> None:
    """Every field of the light message is the serialised message's field, bit for bit."""
    assert (packet.base_lat_rad, packet.base_lon_rad, packet.base_time_s) == (
        wire.base_lat, wire.base_lon, wire.base_time)
    assert len(packet.samples) == len(wire.data)
    for s, hs in zip(packet.samples, wire.data, strict=True):
        assert (packet.sys_id, s.x_m, s.y_m, s.z_dm, s.t_s) == (hs.sys_id, hs.x, hs.y, hs.z, hs.t)
        if s.text is None:
            assert isinstance(hs.sample, imcpy.Temperature)
            assert _same_floats(s.value_c, hs.sample.value)
        else:
            assert isinstance(hs.sample, imcpy.HistoricEvent) and s.text == hs.sample.text


@pytest.mark.parametrize("grid", GRIDS, ids=["37m", "1.3m", "500m"])
def test_packets_split_size_and_decode_as_the_serialised_historic_data(grid):
    rng = random.Random(hash((grid.cell_size_m, 11)) & 0xFFFF)
    # a receiver's grid of another centre and layers: some depths lie on none of them
    other_grid = MissionGrid(grid.centre_lat_deg + 0.01, grid.centre_lon_deg - 0.02,
                             grid.nx, grid.ny, grid.cell_size_m, depths_m=(0.5, 1.0))
    seen = {"several": 0, "full": 0, "errors": 0, "far": 0, "other layers": 0}
    for case in range(150):
        historic = HistoricDataCodec(grid, 0x4100 + case % 5)
        packets = PacketCodec(grid, 0x4100 + case % 5)
        status, cells = _status(rng, grid), _cells(rng, grid)
        try:
            wire = historic.encode(status, cells)
        except ValueError as exc:
            with pytest.raises(ValueError) as caught:
                packets.encode(status, cells)
            assert str(caught.value) == str(exc)
            seen["errors"] += 1
            continue
        light = packets.encode(status, cells)
        assert len(light) == len(wire)
        seen["several"] += len(wire) > 1
        for p, m in zip(light, wire, strict=True):
            data = imcpy.Packet.serialize(m)
            assert packets.size_bytes(p) == historic.size_bytes(m) == len(data)
            received = imcpy.Packet.deserialize(data)
            _assert_same_content(p, received)
            seen["full"] += len(received.data) >= MAX_ITEMS_PER_MESSAGE // 2
            back = packets.decode(p)
            assert back == historic.decode(received)
            seen["far"] += status is not None and status.lat_deg is not None and \
                back.status is not None and back.status.lat_deg is None
            other = PacketCodec(other_grid, 1).decode(p)
            assert other == HistoricDataCodec(other_grid, 1).decode(received)
            seen["other layers"] += other.skipped > 0
    assert seen["several"] > 10 and seen["full"] > 10 and seen["far"] > 10
    if grid.n_layers > 1:
        assert seen["other layers"] > 10
    if grid.cell_size_m == 500.0:
        assert seen["errors"] > 3


@pytest.mark.parametrize("grid", GRIDS[:2], ids=["37m", "1.3m"])
def test_a_codecs_states_of_repeated_parts_are_those_of_a_fresh_codec(grid):
    """A vehicle's states as one long-lived codec encodes them (their texts kept) are the
    serialised HistoricData's, and decode as they do, placed or not, time after time."""
    rng = random.Random(5)
    packets, historic = PacketCodec(grid, 0x4101), HistoricDataCodec(grid, 0x4101)
    parts = [((3, 4), {"b": 2}), (None, {}), ((3, 4), {"b": 2, "a": 7}), ((0, 1), {"a": 7})]
    placed = 0
    for k in range(400):
        destination, acks = parts[rng.randrange(len(parts))]
        far = rng.random() < 0.1  # too far from the base for HistoricSample: pos=none
        la, lo = grid.east_north_m_to_latlon(rng.uniform(-900.0, 900.0) + (9e4 if far else 0.0),
                                             rng.uniform(-900.0, 900.0))
        known = rng.random() < 0.9
        status = PeerStatus("veh-1", T0 + 5.0 * k, float(la) if known else None,
                            float(lo) if known else None, rng.uniform(0.0, 30.0), destination,
                            dict(acks))
        (light,) = packets.encode(status, [])
        (wire,) = historic.encode(status, [])
        received = imcpy.Packet.deserialize(imcpy.Packet.serialize(wire))
        _assert_same_content(light, received)
        assert packets.size_bytes(light) == historic.size_bytes(wire)
        back = packets.decode(light)
        assert back == historic.decode(received)
        placed += back.status is not None and back.status.lat_deg is not None
    assert 200 < placed < 400
    for _ in range(2):  # a name that cannot be sent is refused every time
        with pytest.raises(ValueError, match="source"):
            packets.encode(PeerStatus("veh-1", T0, destination=(3, 4), acks={"b c": 1}), [])
        with pytest.raises(ValueError, match="vehicle"):
            packets.encode(PeerStatus("veh 1", T0, destination=(3, 4), acks={"b": 2}), [])


def test_a_text_counts_its_utf8_bytes():
    # (imcpy reads such texts back byte by byte, so only ASCII names survive HistoricData)
    grid = GRIDS[0]
    status = PeerStatus("båt", T0, destination=(1, 2), acks={"ø": 3})
    cells = [SharedCell("ø", 4, (5, 6), 7.25, T0)]
    (light,) = PacketCodec(grid, 3).encode(status, cells)
    (message,) = HistoricDataCodec(grid, 3).encode(status, cells)
    assert PacketCodec(grid, 3).size_bytes(light) == len(imcpy.Packet.serialize(message))


def test_a_message_without_items_and_one_of_a_stranger():
    grid = GRIDS[0]
    packets = PacketCodec(grid, 7)
    assert packets.encode(None, []) == []
    (state_only,) = packets.encode(PeerStatus("v", T0), [])
    assert packets.size_bytes(state_only) == len(imcpy.Packet.serialize(
        HistoricDataCodec(grid, 7).encode(PeerStatus("v", T0), [])[0]))
    with pytest.raises(ShareFormatError):
        packets.decode(imcpy.Temperature())
    with pytest.raises(ShareFormatError):
        packets.decode(state_only._replace(base_time_s=math.inf))


def test_sample_counts_cross_with_their_cells_and_cost_their_text():
    """A mission counting its samples sends each cell's count in its run's marker; both codecs
    give the cells back with their counts, and a marker whose counts do not match its run is
    refused. Without counts the marker is the plain one."""
    grid = GRIDS[0]
    cells = [SharedCell("a", 10 + k, (3 + k, 4), 7.0 + k, T0 + k, k % 3, n)
             for k, n in enumerate((2, 125, 7))] + [SharedCell("b", 1, (9, 9), 6.5, T0, 0, 3)]
    packets, historic = PacketCodec(grid, 5), HistoricDataCodec(grid, 5)
    (light,) = packets.encode(None, cells)
    (wire,) = historic.encode(None, cells)
    texts = [s.text for s in light.samples if s.text is not None]
    assert texts == ["auvsampler-cells a 10 n=2,125,7", "auvsampler-cells b 1 n=3"]
    received = imcpy.Packet.deserialize(imcpy.Packet.serialize(wire))
    for back in (packets.decode(light), historic.decode(received)):
        got = {(c.sample_id, c.n_samples) for c in back.cells}
        assert got == {(c.sample_id, c.n_samples) for c in cells}
    (uncounted,) = packets.encode(None, [replace(c, n_samples=0) for c in cells])
    assert [s.text for s in uncounted.samples if s.text is not None] == [
        "auvsampler-cells a 10", "auvsampler-cells b 1"]
    assert packets.size_bytes(light) - packets.size_bytes(uncounted) == len(" n=2,125,7 n=3")
    assert all(c.n_samples == 0 for c in packets.decode(uncounted).cells)
    marker = light.samples[0]
    for bad in ("auvsampler-cells a 10 n=2,125", "auvsampler-cells a 10 n=2,125,7,1",
                "auvsampler-cells a 10 n=2,x,7", "auvsampler-cells a 10 n=",
                "auvsampler-cells a 10 m=2,125,7"):
        broken = light._replace(samples=(marker._replace(text=bad), *light.samples[1:]))
        with pytest.raises(ShareFormatError):
            packets.decode(broken)


@pytest.mark.parametrize("axis", ["east", "north"])
def test_a_state_at_the_offsets_limit_encodes_as_the_serialised_historic_data(axis):
    """States either side of HistoricSample's +-32767 m from the base: placed, or at the base
    without a position, alike in both codecs; depths repeated and not."""
    from auvsampler.imc.peer_codec import _base

    grid = GRIDS[0]
    packets, historic = PacketCodec(grid, 0x4101), HistoricDataCodec(grid, 0x4101)
    base_e, base_n = _base(grid)[2]
    outcomes = set()
    for k, offset in enumerate([32766.9, 32767.3, 32767.49, 32767.5, 32767.51, 32767.7]):
        for sign in (1.0, -1.0):
            e, n = (base_e + sign * offset, base_n) if axis == "east" else \
                (base_e, base_n + sign * offset)
            la, lo = grid.east_north_m_to_latlon(e, n)
            status = PeerStatus("veh-1", T0 + 5.0 * k, float(la), float(lo),
                                (0.5, 0.5, 12.25)[k % 3], (3, 4), {"b": 2})
            (wire,) = historic.encode(status, [])
            (light,) = packets.encode(status, [])
            _assert_same_content(light, imcpy.Packet.deserialize(imcpy.Packet.serialize(wire)))
            outcomes.add("placed" if packets.decode(light).status.lat_deg is not None
                         else "base")
    assert outcomes == {"placed", "base"}
