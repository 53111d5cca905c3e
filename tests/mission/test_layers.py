"""Depth layers on the data path: a one-layer mission is unchanged, cells carry their layer
through aggregation, the wire, the run folder and the log, and no map mixes depths."""

from __future__ import annotations

import copy
import csv
import json
from pathlib import Path

import imcpy
import numpy as np
import pytest
from link_support import InstantLink

from auvsampler.agent.aggregation import CellAggregator
from auvsampler.agent.core import DecisionCore
from auvsampler.agent.peer_exchange import SharedCell
from auvsampler.agent.sharing import PeerSharing
from auvsampler.analysis.plot_data import NothingToPlotError
from auvsampler.analysis.track_maps import fig_samples, fig_tracks
from auvsampler.drive.simulated import run_mission
from auvsampler.gp.gridgp import GridGP
from auvsampler.gp.kernels import make_kernel
from auvsampler.grid import MissionGrid
from auvsampler.imc.peer_codec import HistoricDataCodec, decode_share, encode_share
from auvsampler.mission.config_parse import mission_from_dict
from auvsampler.mission.scenarios import load_scenario
from auvsampler.model import Observation
from auvsampler.runs.actor_log import SampleLog, read_log
from auvsampler.runs.layout import CELLS_FILE, SAMPLES_FILE
from auvsampler.runs.reader import RunFolder
from auvsampler.runs.recorder import RunRecorder
from auvsampler.runs.resume import restore_core, resume_state
from auvsampler.runs.writer import RunWriter

T0 = 1_800_000_000.0
LAYERED = MissionGrid(63.47, 7.52, 10, 8, 200.0, depths_m=(0.5, 5.0, 10.0))


def _wire(msg: imcpy.HistoricData) -> imcpy.HistoricData:
    return imcpy.Packet.deserialize(imcpy.Packet.serialize(msg))


# -- the grid's layers ----------------------------------------------------------------------
def test_a_grid_keeps_its_layers_and_old_grids_have_one():
    old = MissionGrid(63.47, 7.52, 10, 8, 200.0, np.zeros((10, 8), bool))
    assert old.depths_m == (0.5,) and old.n_layers == 1
    assert MissionGrid.from_dict(old.to_dict()).depths_m == (0.5,)
    back = MissionGrid.from_dict(LAYERED.to_dict())
    assert back.depths_m == (0.5, 5.0, 10.0) and back.with_land(back.land).n_layers == 3
    legacy = LAYERED.to_dict()
    del legacy["depths_m"]  # a grid written before layers existed
    assert MissionGrid.from_dict(legacy, depth_m=2.0).depths_m == (2.0,)
    for bad in ((), (5.0, 0.5), (0.5, 0.5), (-1.0,), (float("nan"),)):
        with pytest.raises(ValueError, match="depth"):
            MissionGrid(63.47, 7.52, 10, 8, 200.0, depths_m=bad)


def test_the_layer_of_a_depth_is_the_nearest_within_half_the_spacing():
    one = MissionGrid(63.47, 7.52, 10, 8, 200.0, depths_m=(0.5,))
    assert [one.layer_of_depth(d) for d in (0.0, 0.5, 3.0, 900.0)] == [0, 0, 0, 0]
    assert [LAYERED.layer_of_depth(d) for d in (0.0, 0.5, 2.7, 2.8, 7.5, 9.0, 12.5)] == [
        0, 0, 0, 1, 1, 2, 2]
    for far in (-2.0, 12.6, 40.0):
        with pytest.raises(ValueError, match=r"on no layer.*0\.5, 5, 10 m"):
            LAYERED.layer_of_depth(far)
    with pytest.raises(ValueError, match="finite"):
        one.layer_of_depth(float("nan"))
    LAYERED.check_layers([0, 2, 1])
    with pytest.raises(ValueError, match="layer 3 is not a layer of the grid: it has 3"):
        LAYERED.check_layers(np.array([0, 3]))


def test_the_layers_of_many_depths_are_each_depths_layer_and_minus_one_where_refused():
    one = MissionGrid(63.47, 7.52, 10, 8, 200.0, depths_m=(0.5,))
    uneven = MissionGrid(63.47, 7.52, 10, 8, 200.0, depths_m=(0.5, 1.5, 4.0, 4.5, 17.5))
    rng = np.random.default_rng(11)
    for grid in (one, LAYERED, uneven):
        z = np.asarray(grid.depths_m)
        halfway = (z[1:] + z[:-1]) / 2.0  # ties: the shallower layer
        depths = np.concatenate([rng.uniform(-5.0, z[-1] + 10.0, 400), z, halfway,
                                 [np.nan, np.inf, -np.inf, -2.0, 12.6]])

        def one_by_one(d: float, grid: MissionGrid = grid) -> int:
            try:
                return grid.layer_of_depth(d)
            except ValueError:
                return -1

        assert grid.layers_of_depths(depths).tolist() == [one_by_one(d) for d in depths]
    assert LAYERED.layers_of_depths(np.array([[2.75, 12.5], [12.6, 7.5]])).tolist() == [
        [0, 2], [-1, 1]]


# -- aggregation and the decision core ------------------------------------------------------
def test_a_cell_gives_one_observation_per_layer_however_often_a_yo_yo_passes_it():
    agg = CellAggregator("v", 1e-4)
    down_up_down = [(0, 7.0), (0, 7.2), (1, 8.0), (1, 8.2), (0, 7.4), (1, 8.4)]
    for t, (layer, value) in enumerate(down_up_down):
        assert agg.add(float(t), (2, 3), value, layer=layer) == []
    top, deep = agg.add(9.0, (3, 3), 9.0, layer=1)  # the next cell closes both layers
    assert (top.layer, top.n_samples, deep.layer, deep.n_samples) == (0, 3, 1, 3)
    assert top.observation.value_c == pytest.approx(7.2)
    assert deep.observation.value_c == pytest.approx(8.2)
    assert (top.observation.time_s, deep.observation.time_s) == (4.0, 5.0)
    assert [top.observation.sample_id, deep.observation.sample_id] == ["v/0", "v/1"]
    [last] = agg.close()
    assert last.layer == last.observation.layer == 1 and last.n_samples == 1
    assert last.observation.sample_id == "v/2"


def _core(grid: MissionGrid, first_sequence: int = 0) -> DecisionCore:
    model = GridGP(grid, 7.0, make_kernel("matern32", 0.04, 2000.0),
                   vertical_range_m=5.0 if grid.n_layers > 1 else None)
    return DecisionCore(name="v", grid=grid, model=model, planner=None, depth_m=0.5,
                        speed_m_s=1.6, noise_var_c2=1e-4, start_cell=(0, 0), route=[(1, 1)],
                        first_sequence=first_sequence)


def _stream(grid: MissionGrid, cells, per_cell: int = 5):
    rows = [(k, *grid.cell_centre_latlon(c), 7.0 + 0.01 * k)
            for k, c in enumerate(c for c in cells for _ in range(per_cell))]
    return tuple(np.array(x) for x in zip(*rows, strict=True))


def test_the_core_keeps_layers_and_refuses_one_the_grid_lacks():
    one = MissionGrid(63.47, 7.52, 10, 8, 200.0)
    t, lat, lon, val = _stream(one, [(0, 0), (1, 0), (2, 0)])
    plain, explicit = _core(one), _core(one)
    a = plain.add_samples(t, lat, lon, val)
    b = explicit.add_samples(t, lat, lon, val, layers=np.zeros(t.size, int))
    assert [c.observation for c in a] == [c.observation for c in b]
    with pytest.raises(ValueError, match="layer 1 is not a layer of the grid"):
        plain.add_samples(t, lat, lon, val, layers=1)
    with pytest.raises(ValueError, match="layer -1"):
        plain.add_sample(99.0, lat[0], lon[0], 7.0, layer=-1)
    assert plain.stats.samples == t.size  # the refused samples were not counted

    core = _core(LAYERED)
    t, lat, lon, val = _stream(LAYERED, [(0, 0), (0, 0)])
    assert core.add_samples(t, lat, lon, val, layers=[0] * 5 + [2] * 5) == []
    assert [(c.observation.cell, c.layer, c.n_samples) for c in core.close_cell()] == [
        ((0, 0), 0, 5), ((0, 0), 2, 5)]


def test_peer_cells_of_a_layer_the_grid_lacks_are_dropped():
    core = _core(MissionGrid(63.47, 7.52, 10, 8, 200.0))
    cells = [Observation((1, 1), 7.0, 1e-4, "p/0", 0.0, "p"),
             Observation((1, 2), 7.0, 1e-4, "p/1", 0.0, "p", layer=1)]
    assert core.merge_peer_observations(cells, peer="p") == 1
    assert [o.sample_id for o in core.model.observations] == ["p/0"]


# -- the GP -----------------------------------------------------------------------------------
def test_a_one_layer_gp_refuses_another_layer():
    gp = GridGP(LAYERED, 7.0, make_kernel("matern32", 0.04, 2000.0))
    ok = Observation((1, 1), 7.2, 1e-4, "a/0", 0.0, "a")
    deep = Observation((1, 2), 7.9, 1e-4, "a/1", 0.0, "a", layer=1)
    with pytest.raises(ValueError, match="this map has one depth layer; observation 'a/1' is "
                                         "of layer 1"):
        gp.assimilate([ok, deep])
    assert gp.n_observations == 0  # nothing was assimilated
    assert gp.assimilate([ok]) == 1


# -- the wire ---------------------------------------------------------------------------------
def test_the_codec_carries_each_cells_layer():
    cells = [SharedCell("a", k, (k % 10, k % 8), 7.0 + k / 10, T0 + 30.0 * k, layer=k % 3)
             for k in range(7)]
    (msg,) = encode_share(LAYERED, 1, cells=cells)
    back = decode_share(_wire(msg), LAYERED)
    assert [(c.sample_id, c.cell, c.layer) for c in back.cells] == [
        (c.sample_id, c.cell, c.layer) for c in cells]
    temps = [it for it in msg.data if isinstance(it.sample, imcpy.Temperature)]
    assert [it.z for it in temps] == [-5, -50, -100, -5, -50, -100, -5]
    with pytest.raises(ValueError, match="layer 3"):
        encode_share(LAYERED, 1, cells=[SharedCell("a", 0, (1, 1), 7.0, T0, layer=3)])
    temps[0].z = -400  # 40 m: on none of the layers, skipped like a cell off the grid
    stray = decode_share(msg, LAYERED)
    assert [c.sample_id for c in stray.cells] == [f"a/{k}" for k in range(1, 7)]
    assert stray.skipped == 1


def test_a_one_layer_codec_sends_the_grid_depth_and_reads_any_depth_as_layer_0():
    grid = MissionGrid(63.47, 7.52, 10, 8, 200.0, depths_m=(2.0,))
    codec = HistoricDataCodec(grid, 7)
    (msg,) = codec.encode(None, [SharedCell("a", 0, (1, 1), 7.0, T0)])
    assert {it.z for it in msg.data} == {-20}
    for item in msg.data:
        item.z = -35
    assert [c.layer for c in codec.decode(_wire(msg)).cells] == [0]


def test_sharing_passes_layers_both_ways():
    sent: list = []
    a = PeerSharing("a", ["b"], LAYERED, 1e-4, InstantLink(), HistoricDataCodec(LAYERED, 1),
                    lambda peer, msg, delay: sent.append(msg))
    b = PeerSharing("b", ["a"], LAYERED, 1e-4, InstantLink(), HistoricDataCodec(LAYERED, 2),
                    lambda peer, msg, delay: None)
    a.add_own([Observation((1, 1), 7.0, 1e-4, "a/0", 5.0, "a", layer=2),
               Observation((1, 1), 7.1, 1e-4, "a/1", 6.0, "a", layer=0)])
    a.exchange.on_status("b", b.status(9.0, None, None, 0.5, None), 9.0)  # b is heard
    a.share(10.0, a.status(10.0, None, None, 0.5, None))
    got = b.receive("a", _wire(sent[0]), 10.0)
    assert [(o.sample_id, o.layer) for o in got.observations] == [("a/0", 2), ("a/1", 0)]


# -- the run folder and the log ---------------------------------------------------------------
def _layered_folder(path: Path) -> Path:
    grid = MissionGrid(63.47, 7.52, 10, 8, 200.0, depths_m=(0.5, 5.0))
    with RunWriter(path) as w:
        w.write_fields(grid, np.full(grid.shape, 7.0), np.full(grid.shape, 7.1))
        for k in range(12):
            layer = int(k >= 8)
            w.add_sample(float(k), "v", 63.47, 7.52, grid.depths_m[layer], 10.0 * k, 0.0,
                         k % 10, 0, 7.0 + k / 100, layer=layer)
        w.add_cell(4.0, "v", "v/0", 1, 0, 7.02, 1e-4, 4)
        w.add_cell(9.0, "v", "v/1", 1, 0, 7.09, 1e-4, 2, layer=1)
        w.add_track(0.0, "v", 63.47, 7.52, 0.0, 0.0, 0.5)
        w.add_track(11.0, "v", 63.47, 7.52, 110.0, 0.0, 5.0)
    return path


def _drop_column(path: Path, column: str) -> None:
    rows = list(csv.reader(path.read_text().splitlines()))
    j = rows[0].index(column)
    path.write_text("".join(",".join(r[:j] + r[j + 1:]) + "\n" for r in rows))


def test_the_run_folder_writes_and_reads_layers_and_old_folders_read_as_layer_0(tmp_path):
    run = RunFolder.load(_layered_folder(tmp_path / "run"))
    assert run.grid.depths_m == (0.5, 5.0)
    assert run.samples["layer"].tolist() == [0] * 8 + [1] * 4
    assert run.cells["layer"].tolist() == [0, 1]
    for name in (SAMPLES_FILE, CELLS_FILE):
        _drop_column(tmp_path / "run" / name, "layer")
    grid_file = tmp_path / "run" / "grid.json"
    grid = json.loads(grid_file.read_text())
    del grid["depths_m"], grid["format_version"]  # as folders were written before both
    grid_file.write_text(json.dumps(grid))
    old = RunFolder.load(tmp_path / "run")
    assert old.grid.n_layers == 1
    assert old.samples["layer"].tolist() == [0] * 12 and old.cells["layer"].tolist() == [0, 0]
    assert old.samples["value_c"].tolist() == run.samples["value_c"].tolist()


def test_maps_draw_one_layer(tmp_path):
    run = RunFolder.load(_layered_folder(tmp_path / "run"))
    assert "8 samples" in fig_samples(run).axes[0].get_title()
    deep = fig_samples(run, layer=1).axes[0].get_title()
    assert "at 5 m" in deep and "4 samples" in deep
    assert "1 cells sampled at 5 m" in fig_tracks(run, layer=1).axes[0].get_title()
    with pytest.raises(ValueError, match="layer 2"):
        fig_tracks(run, layer=2)
    one = RunFolder.load(_layered_folder(tmp_path / "run2"))
    one.samples = one.samples.where(one.samples["layer"] == 1)
    with pytest.raises(NothingToPlotError, match="in layer 0"):
        fig_samples(one)


def test_the_log_carries_layers_and_resume_reads_them(tmp_path):
    grid = MissionGrid(63.47, 7.52, 10, 8, 200.0, depths_m=(0.5, 5.0))
    log = SampleLog(tmp_path / "agent-v.log")
    writer = RunWriter(tmp_path / "run")
    writer.write_fields(grid, np.full(grid.shape, 7.0), np.full(grid.shape, 7.1))
    rec = RunRecorder(writer, grid, "v", 5.2, log)  # a vehicle at 5.2 m samples layer 1
    core = _core(grid)
    core._on_cell = rec.own_cell
    log.write("mission", vehicle="v", mission_start_posix_s=T0, duration_s=600.0)
    t, lat, lon, val = _stream(grid, [(0, 0), (1, 0), (2, 0)])
    rec.samples(t, lat, lon, val)
    core.add_samples(t, lat, lon, val, layers=rec.layer)
    rec.peer_cells([Observation((4, 4), 7.3, 1e-4, "p/0", 3.0, "p", layer=1)], 4.0)
    log.close()
    writer.close()
    records = read_log(tmp_path / "agent-v.log")
    assert {r["layer"] for r in records if r["k"] in ("sample", "cell", "peer_cell")} == {1}
    state = resume_state(records, "v")
    assert [(o.sample_id, o.layer) for o in state.own_cells] == [("v/0", 1), ("v/1", 1)]
    assert [o.layer for o in state.peer_cells["p"]] == [1]
    core2 = _core(grid)
    assert len(restore_core(core2, state)) == 5  # the open cell, fed again in its layer
    assert [c.layer for c in core2.close_cell()] == [1]
    folder = RunFolder.load(tmp_path / "run")
    assert set(folder.samples["layer"].tolist()) == {1}
    assert folder.cells["layer"].tolist() == [1, 1, 1]


def test_a_yo_yo_cut_short_inside_a_cell_resumes_to_the_same_observations(tmp_path):
    grid = LAYERED
    depths = np.asarray(grid.depths_m)
    t, lat, lon, val = _stream(grid, [(0, 0), (1, 0), (2, 0)], per_cell=9)
    layer = np.tile([0, 1, 2, 1, 0, 1, 2, 1, 0], 3)  # down and up through every layer per cell
    uncut = _core(grid)
    uncut.add_samples(t, lat, lon, val, layers=layer, depths_m=depths[layer])
    log = SampleLog(tmp_path / "agent-v.log")
    rec = RunRecorder(None, grid, "v", 0.5, log)
    core = _core(grid)
    core._on_cell = rec.own_cell
    log.write("mission", vehicle="v", mission_start_posix_s=T0, duration_s=600.0)
    cut = 9 + 5  # the vehicle stops inside the second cell, having sampled all three layers
    rec.samples(t[:cut], lat[:cut], lon[:cut], val[:cut], depth_m=depths[layer[:cut]],
                layers=layer[:cut])
    closed = core.add_samples(t[:cut], lat[:cut], lon[:cut], val[:cut], layers=layer[:cut],
                              depths_m=depths[layer[:cut]])
    assert [c.layer for c in closed] == [0, 1, 2]  # the first cell: one observation per layer
    log.close()
    state = resume_state(read_log(tmp_path / "agent-v.log"), "v")
    again = _core(grid, first_sequence=state.next_sequence)
    assert len(restore_core(again, state)) == 5  # the second cell's samples, fed again
    again.add_samples(t[cut:], lat[cut:], lon[cut:], val[cut:], layers=layer[cut:],
                      depths_m=depths[layer[cut:]])
    want = uncut.close_cell()
    got = again.close_cell()
    assert [c.observation for c in got] == [c.observation for c in want]
    assert sorted(o.sample_id for o in again.model.observations) == sorted(
        o.sample_id for o in uncut.model.observations)
    assert len(uncut.model.observations) == 9  # three cells x three layers


def test_a_log_written_before_layers_resumes_as_layer_0():
    grid = MissionGrid(63.47, 7.52, 10, 8, 200.0, depths_m=(0.5, 5.0))
    lat, lon = grid.cell_centre_latlon((3, 3))
    records = [
        {"k": "mission", "vehicle": "v", "mission_start_posix_s": T0, "duration_s": 600.0},
        {"k": "cell", "t": 4.0, "id": "v/0", "ix": 2, "iy": 3, "value_c": 7.0,
         "noise_var_c2": 1e-4, "n": 4},
        {"k": "peer_cell", "t": 3.0, "recv_t": 4.0, "id": "p/0", "source": "p", "ix": 4,
         "iy": 4, "value_c": 7.3, "noise_var_c2": 1e-4},
        *({"k": "sample", "t": 5.0 + k, "lat_deg": lat, "lon_deg": lon, "depth_m": 0.5,
           "east_m": 0.0, "north_m": 0.0, "ix": 3, "iy": 3, "value_c": 7.1} for k in range(3)),
    ]
    state = resume_state(records, "v")
    assert state.own_cells[0].layer == state.peer_cells["p"][0].layer == 0
    core = _core(grid)
    assert len(restore_core(core, state)) == 3
    assert [c.layer for c in core.close_cell()] == [0]


# -- a one-layer mission end to end -------------------------------------------------------------
def _mission():
    """Two vehicles over a lossy link (the wire codec), the second at its own depth."""
    m = load_scenario("default").with_overrides(duration_h=0.25, seed=3)
    m = m.with_setting("communication.mode", "link")
    m = m.with_setting("communication.loss_probability", 0.2)
    m = m.with_setting("sensor.noise_sd_c", 0.005)
    raw = copy.deepcopy(m.raw)
    for name, value in (("seed", m.seed), ("duration_h", m.duration_h), ("name", m.name)):
        raw[name] = value
    raw.setdefault("data", {})["file"] = m.data.file
    raw["vehicles"][1]["depth_m"] = 3.0
    return mission_from_dict(raw, source=m.source, base_dir=m.base_dir)


def _same(a: object, b: object) -> bool:
    """Summaries equal but for wall-clock timings."""
    timing = {"wall_seconds", "speedup_vs_real_time", "planning_time_s", "seconds"}
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a if k not in timing)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def test_a_one_layer_mission_is_layer_0_throughout(tmp_path, monkeypatch):
    mission = _mission()
    before = run_mission(mission, tmp_path / "run").summary
    run = RunFolder.load(tmp_path / "run")
    assert run.grid.depths_m == (mission.grid.depth_m,)
    assert set(run.samples["layer"].tolist()) == set(run.cells["layer"].tolist()) == {0}
    assert before["messages_sent"] > 0

    # the layer a vehicle runner takes from its vehicle's depth changes nothing on one layer
    plain = DecisionCore.add_samples

    def with_layer(self, times_s, lat_deg, lon_deg, values_c, layers=0, depths_m=None):
        return plain(self, times_s, lat_deg, lon_deg, values_c,
                     layers=self.grid.layer_of_depth(self.depth_m), depths_m=depths_m)

    monkeypatch.setattr(DecisionCore, "add_samples", with_layer)
    assert _same(run_mission(mission).summary, before)


def test_layer_land_masks_per_depth_layer() -> None:
    land0 = np.zeros((4, 3), bool)
    land0[0, 0] = True
    deeper = land0.copy()
    deeper[3, :] = True  # the bottom rises there: land below
    grid = MissionGrid(63.4, 10.4, 4, 3, 100.0, depths_m=(0.5, 5.0),
                       layer_land=np.stack([land0, deeper]))
    assert grid.volume_shape == (2, 4, 3)
    assert np.array_equal(grid.land, land0)
    assert grid.is_ocean_at((3, 1), 0) and not grid.is_ocean_at((3, 1), 1)
    assert not grid.is_ocean_at((0, 0), 1) and not grid.is_ocean_at((1, 1), 2)
    assert grid.layer_ocean.sum() == 11 + 8
    same = grid.with_land(land0)  # one mask for every layer
    assert np.array_equal(same.layer_land[1], land0)


def test_layer_land_must_fit_the_grid() -> None:
    with pytest.raises(ValueError, match="layers, nx, ny"):
        MissionGrid(63.4, 10.4, 4, 3, 100.0, depths_m=(0.5, 5.0),
                    layer_land=np.zeros((3, 4, 3), bool))
    with pytest.raises(ValueError, match="first layer"):
        MissionGrid(63.4, 10.4, 4, 3, 100.0, land=np.ones((4, 3), bool), depths_m=(0.5, 5.0),
                    layer_land=np.zeros((2, 4, 3), bool))
