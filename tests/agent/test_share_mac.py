"""Sharing messages tagged with a fleet key: checked by peers that hold it, readable by all."""

from __future__ import annotations

import json

import imcpy
import numpy as np
import pytest

from auvsampler.agent.peer_checks import PeerChecks
from auvsampler.agent.peer_exchange import PeerStatus, ShareAuthError, SharedCell
from auvsampler.agent.plausible import PlausibleRange
from auvsampler.agent.sharing import PeerSharing
from auvsampler.cli import main
from auvsampler.grid import MissionGrid
from auvsampler.imc.peer_codec import HistoricDataCodec, decode_share, message_size_bytes
from auvsampler.imc.share_mac import MAC_TAG
from auvsampler.imc.share_packets import PacketCodec
from auvsampler.mission.config import ConfigError, mission_to_toml
from auvsampler.mission.config_parse import load_mission
from auvsampler.mission.links import LinkModel
from auvsampler.mission.scenarios import scenario_path

GRID = MissionGrid(63.47, 7.52, 20, 20, 100.0)
T0 = 1_797_000_000.0
KEY = b"a fleet key of the survey"
CELLS = [SharedCell("peer", k, (k, 2 * k % 20), 7.0 + k / 10.0, T0 + 30.0 * k) for k in range(8)]
STATUS = PeerStatus("peer", T0 + 300.0, 63.47, 7.52, 0.5, (4, 5), {"me": 3})


def test_a_tagged_message_reads_alike_with_the_key_and_without_it():
    tagged = HistoricDataCodec(GRID, 7, KEY).encode(STATUS, CELLS)[0]
    plain = HistoricDataCodec(GRID, 7).encode(STATUS, CELLS)[0]
    wire = imcpy.Packet.deserialize(imcpy.Packet.serialize(tagged))
    assert len(wire.data) == len(plain.data) + 1
    assert list(wire.data)[-1].sample.text.startswith(MAC_TAG + " ")
    with_key = decode_share(wire, GRID, KEY)
    without = decode_share(wire, GRID)      # Neptus, or a peer without the key
    assert with_key.cells == without.cells == decode_share(plain, GRID).cells
    assert with_key.status == without.status
    # the fast simulator's light messages carry the same tag, bytes for bytes
    light = PacketCodec(GRID, 7, KEY).encode(STATUS, CELLS)[0]
    assert light.samples[-1].text == list(wire.data)[-1].sample.text
    assert PacketCodec(GRID, 7, KEY).size_bytes(light) == message_size_bytes(tagged)
    assert PacketCodec(GRID, 7, KEY).decode(light).cells == with_key.cells


def test_forged_altered_and_untagged_messages_are_refused():
    codec = HistoricDataCodec(GRID, 7, KEY)
    altered = imcpy.Packet.deserialize(imcpy.Packet.serialize(codec.encode(None, CELLS)[0]))
    altered.data[1].sample.value = 30.0
    forged = HistoricDataCodec(GRID, 7, b"someone else's key!!").encode(None, CELLS)[0]
    untagged = HistoricDataCodec(GRID, 7).encode(None, CELLS)[0]
    for msg in (altered, forged, untagged):
        with pytest.raises(ShareAuthError):
            decode_share(imcpy.Packet.deserialize(imcpy.Packet.serialize(msg)), GRID, KEY)
    checks = PeerChecks(GRID, PlausibleRange(6.0, 9.0), frozenset({"me", "peer"}), 3600.0,
                        5.0)
    sharing = PeerSharing("me", ("peer",), GRID, 1e-6,
                          LinkModel(load_mission(scenario_path("default")).communication,
                                    np.random.default_rng(0)), codec, lambda *a: None,
                          checks=checks)
    sharing.start_posix_s = T0
    for msg in (altered, forged, untagged):
        assert sharing.receive("peer", msg, 600.0).observations == []
    assert checks.by_peer() == {"peer": {"unauthenticated": 3}}
    good = sharing.receive("peer", codec.encode(None, CELLS)[0], 600.0)
    assert len(good.observations) == len(CELLS)


def _mission_file(tmp_path, comm: str) -> str:
    text = scenario_path("default").read_text().replace(
        '[communication]\nmode = "perfect"', f'[communication]\nmode = "perfect"\n{comm}')
    path = tmp_path / "keyed.toml"
    path.write_text(text)
    return str(path)


def test_the_key_from_the_mission_file_or_a_file_it_names(tmp_path):
    (tmp_path / "fleet.key").write_text("  a fleet key of the survey\n")
    named = load_mission(_mission_file(tmp_path, 'fleet_key_file = "fleet.key"'))
    assert named.communication.key_bytes() == KEY
    inline = load_mission(_mission_file(tmp_path, f'fleet_key = "{KEY.decode()}"'))
    assert inline.communication.key_bytes() == KEY
    # the resolved config never holds the key itself, nor does the mission's repr
    assert KEY.decode() not in mission_to_toml(inline) + repr(inline)
    assert "fleet.key" in mission_to_toml(named)
    for comm, message in (('fleet_key = "short"', "at least 16 characters"),
                          ('fleet_key_file = "missing.key"', "cannot read it"),
                          ('fleet_key = 5', "must be a string")):
        with pytest.raises(ConfigError, match=message):
            load_mission(_mission_file(tmp_path, comm))


def test_a_keyed_fleet_decides_and_maps_as_an_open_one(tmp_path, capsys):
    keyed = _mission_file(tmp_path, f'fleet_key = "{KEY.decode()}"')
    for name, mission in (("open", "default"), ("keyed", keyed)):
        assert main(["sim", mission, "--hours", "2", "--out", str(tmp_path / name),
                     "--no-progress"]) == 0
    open_s, keyed_s = (json.loads((tmp_path / n / "summary.json").read_text())
                       for n in ("open", "keyed"))
    assert keyed_s["mae_final"] == open_s["mae_final"]
    assert (tmp_path / "open" / "decisions.jsonl").read_text().count("waypoint") == \
        (tmp_path / "keyed" / "decisions.jsonl").read_text().count("waypoint")
    assert keyed_s["message_bytes_sent"] > open_s["message_bytes_sent"]
    assert all(v["peer_rejects"] == {} for v in keyed_s["per_vehicle"].values())
