"""Observations that count with their samples' noise (``gp.sample_noise_var_c2``): a cell mean
of n samples has the nugget plus the sample noise over n, and the count travels with the cell
to the peers, the log and a resumed vehicle."""

from __future__ import annotations

import csv

import pytest
from link_support import InstantLink

from auvsampler.agent.aggregation import CellAggregator
from auvsampler.agent.sharing import PeerSharing
from auvsampler.drive.simulated import run_mission
from auvsampler.grid import MissionGrid
from auvsampler.imc.peer_codec import HistoricDataCodec
from auvsampler.mission.scenarios import load_scenario
from auvsampler.model import Observation
from auvsampler.runs.actor_log import SampleLog, read_log
from auvsampler.runs.layout import CELLS_FILE
from auvsampler.runs.recorder import RunRecorder
from auvsampler.runs.resume import resume_state

GRID = MissionGrid(63.47, 7.52, 10, 8, 200.0, depths_m=(0.5, 5.0))
NUGGET, SAMPLE = 1e-6, 2.5e-5


def test_a_cell_mean_has_the_nugget_and_its_samples_noise_over_their_count():
    counted = CellAggregator("v", NUGGET, sample_noise_var_c2=SAMPLE)
    plain = CellAggregator("v", NUGGET)
    for agg in (counted, plain):
        for t in range(4):
            agg.add(float(t), (1, 1), 7.0 + t)
        agg.add(4.0, (1, 1), 6.0, layer=1)
    a, b = counted.close(), plain.close()
    assert [c.observation.n_samples for c in a] == [c.n_samples for c in a] == [4, 1]
    assert [c.observation.noise_var_c2 for c in a] == pytest.approx(
        [NUGGET + SAMPLE / 4, NUGGET + SAMPLE])
    assert [c.observation.noise_var_c2 for c in b] == [NUGGET, NUGGET]
    with pytest.raises(ValueError, match="sample_noise_var_c2"):
        CellAggregator("v", NUGGET, sample_noise_var_c2=-1.0)


def _shared(sample_var: float) -> list[Observation]:
    """What b receives of a's two cells (of 125 and 2 samples) when both count with
    ``sample_var``."""
    sent: list = []
    a = PeerSharing("a", ["b"], GRID, NUGGET, InstantLink(), HistoricDataCodec(GRID, 1),
                    lambda peer, msg, delay: sent.append(msg), sample_noise_var_c2=sample_var)
    b = PeerSharing("b", ["a"], GRID, NUGGET, InstantLink(), HistoricDataCodec(GRID, 2),
                    lambda peer, msg, delay: None, sample_noise_var_c2=sample_var)
    a.add_own([Observation((1, 1), 7.0, NUGGET + sample_var / 125, "a/0", 5.0, "a",
                           n_samples=125),
               Observation((2, 1), 7.1, NUGGET + sample_var / 2, "a/1", 6.0, "a", layer=1,
                           n_samples=2)])
    a.exchange.on_status("b", b.status(9.0, None, None, 0.5, None), 9.0)  # b is heard
    a.share(10.0, a.status(10.0, None, None, 0.5, None))
    return b.receive("a", sent[0], 10.0).observations


def test_a_peer_receives_each_cell_with_its_count_and_noise():
    got = _shared(SAMPLE)
    assert [(o.sample_id, o.n_samples) for o in got] == [("a/0", 125), ("a/1", 2)]
    assert [o.noise_var_c2 for o in got] == pytest.approx(
        [NUGGET + SAMPLE / 125, NUGGET + SAMPLE / 2])
    plain = _shared(0.0)  # a mission without counts sends none
    assert [(o.n_samples, o.noise_var_c2) for o in plain] == [(0, NUGGET), (0, NUGGET)]


def test_the_log_keeps_a_peers_count_and_a_resumed_vehicle_reads_it(tmp_path):
    log = SampleLog(tmp_path / "agent-v.log")
    log.write("mission", vehicle="v", mission_start_posix_s=1.8e9, duration_s=600.0)
    rec = RunRecorder(None, GRID, "v", 0.5, log)
    rec.peer_cells([Observation((4, 4), 7.3, NUGGET + SAMPLE / 3, "p/0", 3.0, "p",
                                n_samples=3)], 4.0)
    log.close()
    state = resume_state(read_log(tmp_path / "agent-v.log"), "v")
    assert [(o.n_samples, o.noise_var_c2) for o in state.peer_cells["p"]] == [
        (3, NUGGET + SAMPLE / 3)]


def test_in_a_counting_mission_every_holder_has_a_cell_with_its_sources_count(tmp_path):
    mission = load_scenario("volume").with_overrides(duration_h=0.3)
    mission = mission.with_setting("gp.sample_noise_var_c2", SAMPLE)
    run_mission(mission, tmp_path / "run")
    with open(tmp_path / "run" / CELLS_FILE) as f:
        rows = list(csv.DictReader(f))
    own = {r["sample_id"]: r for r in rows if r["holder"] == r["vehicle"]}
    peers = [r for r in rows if r["holder"] != r["vehicle"]]
    assert own and peers
    counts = {int(r["n_samples"]) for r in own.values()}
    assert min(counts) >= 1 and len(counts) > 1  # a yo-yo's crossings and more
    for r in peers:
        source = own[r["sample_id"]]
        assert (r["n_samples"], r["noise_var_c2"]) == (source["n_samples"],
                                                       source["noise_var_c2"])
        assert float(r["noise_var_c2"]) == pytest.approx(
            NUGGET + SAMPLE / int(r["n_samples"]))
