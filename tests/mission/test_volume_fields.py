"""Mission fields over depth layers: config, land per layer, prior/truth volumes, files, metrics."""

from __future__ import annotations

import csv
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from auvsampler import default_data_file
from auvsampler.cli import main as cli_main
from auvsampler.grid import MissionGrid
from auvsampler.mission.config import ConfigError, GridConfig, mission_to_toml
from auvsampler.mission.config_parse import load_mission, mission_from_dict
from auvsampler.mission.metrics import field_metrics, layer_mae_c, mae_c, rmse_c
from auvsampler.mission.mission_fields import (
    build_mission_fields,
    mission_grid,
    read_mission,
    write_mission,
)
from auvsampler.mission.summary import (
    metrics_row,
    metrics_summary,
    model_metrics,
    prior_metrics,
)
from auvsampler.runs.layout import METRIC_COLUMNS, layer_metric_columns
from auvsampler.runs.reader import RunFolder
from auvsampler.runs.writer import RunWriter
from oceanserver import open_field

CF_CUT = Path(__file__).resolve().parents[1] / "data" / "norkyst_cut.nc"
DEPTHS_M = (0.5, 5.0, 10.0, 20.0, 200.0)
VEHICLES = [{"name": "a", "start_cell": [0, 0]}]


@pytest.fixture(scope="module")
def field():
    with open_field(default_data_file()) as f:
        yield f


@pytest.fixture(scope="module")
def volume(field):
    """A 50 x 50 grid of 500 m cells (the coast at its edge) at five layers."""
    return build_mission_fields(field, 50, 50, 500.0, depths_m=DEPTHS_M)


def _sampled(field, grid: MissionGrid, depth_m: float, t: float) -> np.ndarray:
    lat, lon = grid.cell_centres_latlon()
    return field.sample(["temperature"], lat, lon, depth_m, t).values["temperature"].reshape(
        grid.shape)


def _grid_of(raw_grid: dict) -> GridConfig:
    return mission_from_dict({"grid": raw_grid, "vehicles": VEHICLES}).grid


# -- config -----------------------------------------------------------------------------------
def test_config_depths_default_to_the_one_depth_and_parse() -> None:
    assert _grid_of({}).depths_m == (0.5,) and _grid_of({}).depth_m == 0.5
    assert _grid_of({"depth_m": 2.0}).depths_m == (2.0,)
    g = _grid_of({"depths_m": [1, 5.0, 10]})
    assert g.depths_m == (1.0, 5.0, 10.0) and g.depth_m == 1.0  # depth_m: the shallowest
    assert _grid_of({"depths_m": [1, 5, 10], "depth_m": 5}).depth_m == 5.0
    assert GridConfig(depth_m=3.0).depths_m == (3.0,)
    m = mission_from_dict({"grid": {"depths_m": [1, 5]}, "vehicles": VEHICLES})
    assert m.vehicle("a").depth_m == 1.0  # vehicles default to the grid's depth_m


@pytest.mark.parametrize("raw, words", [
    ({"depths_m": [5, 1]}, ["grid.depths_m", "increase strictly"]),
    ({"depths_m": [1, 1]}, ["grid.depths_m", "increase strictly"]),
    ({"depths_m": [-1, 1]}, ["grid.depths_m", ">= 0"]),
    ({"depths_m": []}, ["grid.depths_m", "non-empty"]),
    ({"depths_m": 5}, ["grid.depths_m", "list"]),
    ({"depths_m": [1, "deep"]}, ["grid.depths_m"]),
    ({"depths_m": [1, True]}, ["grid.depths_m"]),
    ({"depths_m": [float(k) for k in range(41)]}, ["grid.depths_m", "at most 40"]),
    ({"depths_m": [1, 5], "depth_m": 2}, ["grid.depth_m", "grid.depths_m"]),
])
def test_config_depths_errors_name_the_keys(raw, words) -> None:
    with pytest.raises(ConfigError) as err:
        _grid_of(raw)
    for w in words:
        assert w in str(err.value)


def test_resolved_config_round_trips_the_layers(tmp_path) -> None:
    one = mission_from_dict({"vehicles": VEHICLES})
    assert "depths_m" not in mission_to_toml(one)  # one layer: depth_m alone, as before
    vol = mission_from_dict({"grid": {"depths_m": [0.5, 5, 20], "depth_m": 5},
                             "vehicles": VEHICLES})
    text = mission_to_toml(vol)
    assert "depths_m = [0.5, 5.0, 20.0]" in text
    path = tmp_path / "m.toml"
    path.write_text(text)
    again = load_mission(path)
    assert again.grid == vol.grid and again.grid.depths_m == (0.5, 5.0, 20.0)
    plain = mission_from_dict({"grid": {"depths_m": [0.5, 5]}, "vehicles": VEHICLES})
    changed = plain.with_setting("grid.depths_m", [1.0, 2.0])
    assert changed.grid.depths_m == (1.0, 2.0) and changed.grid.depth_m == 1.0
    with pytest.raises(ConfigError, match="grid.depth_m 5 is not one of grid.depths_m"):
        again.with_setting("grid.depths_m", [1.0, 2.0])


# -- fields per layer -------------------------------------------------------------------------
def test_layer_land_from_the_embedded_file(field, volume) -> None:
    grid = volume.grid
    assert grid.depths_m == DEPTHS_M and grid.layer_land.shape == (5, 50, 50)
    counts = grid.layer_land.sum(axis=(1, 2))
    assert counts[0] > 0 and counts[-1] > counts[0]  # coast at the surface, more below
    for k, d in enumerate(DEPTHS_M):
        first = _sampled(field, grid, d, field.time_posix_s[0])
        np.testing.assert_array_equal(grid.layer_land[k], np.isnan(first))
        if k:  # a cell that is land (or below the bottom) above is so below
            assert not (grid.layer_land[k - 1] & ~grid.layer_land[k]).any()
    np.testing.assert_array_equal(grid.land, grid.layer_land[0])


def test_prior_and_truth_volumes_are_the_field_at_each_layer(field, volume) -> None:
    grid, t = volume.grid, field.time_posix_s
    assert volume.is_volume and volume.depths_m == DEPTHS_M and volume.depth_m == 0.5
    assert volume.steps_c.shape == (3, 5, 50, 50)
    assert volume.prior_c.shape == volume.truth_c.shape == grid.volume_shape
    for k, d in enumerate(DEPTHS_M):
        sea = ~grid.layer_land[k]
        for s in range(len(t)):
            np.testing.assert_allclose(volume.steps_c[s, k][sea],
                                       _sampled(field, grid, d, t[s])[sea])
        np.testing.assert_allclose(volume.prior_c[k][sea],
                                   volume.steps_c[:, k].mean(axis=0)[sea])
        np.testing.assert_allclose(volume.truth_c[k][sea], _sampled(field, grid, d, t[-1])[sea])
        for arr in (volume.prior_c[k], volume.truth_c[k], volume.steps_c[0, k]):
            assert np.isnan(arr[grid.layer_land[k]]).all() and np.isfinite(arr[sea]).all()
    ocean = grid.layer_ocean
    assert volume.prior_mae_c() == pytest.approx(
        np.mean(np.abs(volume.prior_c[ocean] - volume.truth_c[ocean])))
    flat = build_mission_fields(field, 50, 50, 500.0, depths_m=DEPTHS_M, prior="flat")
    assert np.ptp(flat.prior_c[ocean]) == 0
    assert flat.prior_c[ocean][0] == pytest.approx(np.nanmean(volume.steps_c))


def test_one_layer_default_unchanged(field) -> None:
    default = build_mission_fields(field)
    listed = build_mission_fields(field, depths_m=[0.5])
    assert not default.is_volume and default.grid.depths_m == (0.5,)
    assert default.steps_c.shape == (3, 50, 50) and default.prior_c.shape == (50, 50)
    for a, b in ((default.steps_c, listed.steps_c), (default.prior_c, listed.prior_c),
                 (default.truth_c, listed.truth_c), (default.grid.land, listed.grid.land)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(default.truth_c,
                                  _sampled(field, default.grid, 0.5, field.time_posix_s[-1]))
    np.testing.assert_array_equal(default.prior_c, default.steps_c.mean(axis=0))
    np.testing.assert_array_equal(default.map_land, default.grid.land)
    g = mission_grid(field, 30, 30, 500.0, depth_m=5.0)
    assert g.n_layers == 1 and g.layer_land.shape == (1, 30, 30)
    np.testing.assert_array_equal(g.land, np.isnan(_sampled(field, g, 5.0,
                                                            field.time_posix_s[0])))


def test_layers_below_the_file_or_without_sea_are_refused(field) -> None:
    with pytest.raises(ConfigError, match="300 m lies below the deepest level.*275 m"):
        build_mission_fields(field, 10, 10, depths_m=[0.5, 300.0])
    b = field.bathymetry_m
    j, i = np.unravel_index(np.nanargmin(b), b.shape)  # the shallowest node, 24 m deep
    lat, lon = field.node_latlon_deg()
    with pytest.raises(ConfigError, match="no sea cell.*at 60 m"):
        build_mission_fields(field, 3, 3, 100.0, (float(lat[j, i]), float(lon[j, i])),
                             depths_m=[0.5, 10.0, 60.0])
    with pytest.raises(ConfigError, match="depth_m 2 is not one of"):
        build_mission_fields(field, 10, 10, depth_m=2.0, depths_m=[0.5, 5.0])


def test_cf_zlevel_file_layers() -> None:
    with open_field(CF_CUT) as cf:
        f = build_mission_fields(cf, 30, 30, 500.0, depths_m=[0.0, 10.0, 50.0])
        assert f.prior_c.shape == (3, 30, 30)
        counts = f.grid.layer_land.sum(axis=(1, 2))
        assert counts[2] > counts[0] > 0
        for k, d in enumerate(f.depths_m):
            sea = ~f.grid.layer_land[k]
            np.testing.assert_allclose(f.truth_c[k][sea],
                                       _sampled(cf, f.grid, d, cf.time_posix_s[-1])[sea])
        with pytest.raises(ConfigError, match="below the deepest level"):
            build_mission_fields(cf, 10, 10, depths_m=[0.0, 60.0])


# -- files ------------------------------------------------------------------------------------
def test_mission_files_round_trip_a_volume(volume, tmp_path) -> None:
    write_mission(volume, tmp_path, {"a": (25, 25)})
    with netCDF4.Dataset(tmp_path / "mission.nc") as ds:
        assert ds["prior"].dimensions == ("layer", "ix", "iy")
        assert list(ds["layer_depth"][:]) == list(DEPTHS_M)
    back, meta = read_mission(tmp_path)
    assert back.grid.depths_m == DEPTHS_M and meta["prior_mae_c"] == pytest.approx(
        volume.prior_mae_c())
    np.testing.assert_array_equal(back.grid.layer_land, volume.grid.layer_land)
    for a, b in ((back.steps_c, volume.steps_c), (back.prior_c, volume.prior_c),
                 (back.truth_c, volume.truth_c)):
        np.testing.assert_array_equal(a, b)


def test_one_layer_mission_file_keeps_its_layout(field, tmp_path) -> None:
    f = build_mission_fields(field, 10, 10)
    write_mission(f, tmp_path)
    with netCDF4.Dataset(tmp_path / "mission.nc") as ds:
        assert "layer" not in ds.dimensions and "layer_land" not in ds.variables
    back, _ = read_mission(tmp_path)
    assert back.prior_c.shape == (10, 10)
    np.testing.assert_array_equal(back.truth_c, f.truth_c)


def test_premission_command_writes_a_volume(tmp_path, capsys) -> None:
    out = tmp_path / "m"
    assert cli_main(["premission", "--out", str(out), "--nx", "12", "--ny", "12",
                     "--depths-m", "0.5,10,200"]) == 0
    text = capsys.readouterr().out
    assert "depth 0.5, 10, 200 m" in text and text.count("layer ") == 3
    back, _ = read_mission(out)
    assert back.prior_c.shape == (3, 12, 12)


def _metrics_header(path: Path) -> list[str]:
    with open(path / "metrics.csv", newline="") as fh:
        return next(csv.reader(fh))


def test_run_folder_round_trips_a_volume(volume, tmp_path) -> None:
    grid = volume.grid
    layers = layer_metric_columns(grid.n_layers)
    assert layers == [f"mae_c_layer{k}" for k in range(5)]
    mean = np.where(grid.layer_land, np.nan, volume.truth_c + 0.01)
    sd = np.where(grid.layer_land, np.nan, 0.1)
    with RunWriter(tmp_path) as w:
        w.write_fields(grid, volume.prior_c, volume.truth_c, volume.truth_time_posix_s)
        row = dict.fromkeys(layers, 0.01)
        w.add_metrics(10.0, "combined", 0.01, 0.01, 0.01, 0.1, 3, 50.0, **row)
        with pytest.raises(ValueError, match="layer columns"):
            w.add_metrics(20.0, "combined", 0.01, 0.01, 0.01, 0.1, 3, 50.0)
        w.add_snapshot(10.0, "combined", mean, sd)
        with pytest.raises(ValueError, match="shape"):
            w.add_snapshot(20.0, "combined", mean[0], sd[0])
    assert _metrics_header(tmp_path) == list(METRIC_COLUMNS) + layers
    run = RunFolder.load(tmp_path)
    assert run.grid.depths_m == DEPTHS_M
    np.testing.assert_array_equal(run.grid.layer_land, grid.layer_land)
    np.testing.assert_array_equal(run.land, grid.land)
    np.testing.assert_array_equal(run.prior_c, volume.prior_c)
    np.testing.assert_array_equal(run.truth_c, volume.truth_c)
    assert list(run.metrics["mae_c_layer4"]) == [0.01]
    t, m, s = run.snapshots.last("combined")
    assert t == 10.0 and m.shape == grid.volume_shape
    np.testing.assert_allclose(m, mean.astype(np.float32))
    with RunWriter(tmp_path, append=True) as w:  # a resumed volume run keeps its columns
        w.write_fields(grid, volume.prior_c, volume.truth_c)
        w.add_metrics(20.0, "combined", 0.02, 0.02, 0.02, 0.1, 4, 60.0, **row)
    assert list(RunFolder.load(tmp_path).metrics["time_s"]) == [10.0, 20.0]


def test_one_layer_run_folder_unchanged(field, tmp_path) -> None:
    f = build_mission_fields(field, 8, 8)
    with RunWriter(tmp_path) as w:
        w.write_fields(f.grid, f.prior_c, f.truth_c)
        w.add_metrics(10.0, "combined", 0.02, 0.03, 0.05, 0.1, 1, 15.0)
    assert _metrics_header(tmp_path) == list(METRIC_COLUMNS)
    with np.load(tmp_path / "fields.npz") as npz:
        assert sorted(npz.files) == ["land", "prior_c", "truth_c"]
    run = RunFolder.load(tmp_path)
    assert run.prior_c.shape == (8, 8) and set(run.metrics) == set(METRIC_COLUMNS)
    layered = MissionGrid(f.grid.centre_lat_deg, f.grid.centre_lon_deg, 8, 8, 200.0,
                          depths_m=(0.5, 5.0))
    with RunWriter(tmp_path / "maps", overwrite=True) as w:  # a layered grid, first-layer maps
        w.write_fields(layered, f.prior_c, f.truth_c)
        w.add_metrics(10.0, "combined", 0.02, 0.03, 0.05, 0.1, 1, 15.0)
    assert _metrics_header(tmp_path / "maps") == list(METRIC_COLUMNS)
    assert RunFolder.load(tmp_path / "maps").prior_c.shape == (8, 8)


# -- metrics ----------------------------------------------------------------------------------
class StandInVolumeModel:
    """The contract metrics reads of a map: ``mean_grid()`` and ``sd_grid()`` shaped like the
    mission's truth (a volume on a grid of several layers)."""

    def __init__(self, grid: MissionGrid, mean_c: np.ndarray, sd_c: np.ndarray) -> None:
        self.grid, self._mean, self._sd = grid, mean_c, sd_c

    def mean_grid(self) -> np.ndarray:
        return self._mean

    def sd_grid(self) -> np.ndarray:
        return self._sd


def test_volume_metrics_per_layer_and_over_the_volume(volume) -> None:
    grid = volume.grid
    offsets = np.array([0.0, 0.01, 0.02, 0.03, 0.05]).reshape(5, 1, 1)
    mean = np.where(grid.layer_land, np.nan, volume.truth_c + offsets)
    sd = np.where(grid.layer_land, np.nan, 0.2)
    model = StandInVolumeModel(grid, mean, sd)
    _, _, m = model_metrics(volume, model)
    sea = grid.layer_ocean
    n = sea.sum(axis=(1, 2))
    assert m["mae_c"] == pytest.approx(float((offsets.ravel() * n).sum() / n.sum()))
    assert m["mean_sd_c"] == pytest.approx(0.2)
    for k in range(5):
        assert m[f"mae_c_layer{k}"] == pytest.approx(offsets.ravel()[k], abs=1e-12)
    assert list(m) == ["mae_c", "rmse_c", "mae_hotspot_c", "mean_sd_c", *layer_metric_columns(5)]
    rows = [metrics_row(0.0, "combined", m, 1, 0.0), metrics_row(600.0, "combined", m, 2, 9.0)]
    summary = metrics_summary(rows, "combined")
    assert summary["mae_final"] == m["mae_c"]
    assert summary["mae_final_layers"] == pytest.approx(offsets.ravel().tolist(), abs=1e-12)
    prior = prior_metrics(volume)
    assert prior["mae_prior"] == pytest.approx(volume.prior_mae_c())
    assert prior["mae_prior_layers"] == layer_mae_c(volume.truth_c, volume.prior_c,
                                                    grid.layer_land)
    with pytest.raises(ValueError, match="the mission's maps are"):
        model_metrics(volume, StandInVolumeModel(grid, mean[0], sd[0]))


def test_one_layer_metrics_unchanged(field) -> None:
    f = build_mission_fields(field, 10, 10)
    mean = f.truth_c + 0.01
    sd = np.full(f.grid.shape, 0.1)
    _, _, m = model_metrics(f, StandInVolumeModel(f.grid, mean, sd))
    assert m == field_metrics(f.truth_c, mean, sd, land=f.grid.land)
    assert list(m) == ["mae_c", "rmse_c", "mae_hotspot_c", "mean_sd_c"]
    _, _, m1 = model_metrics(f, StandInVolumeModel(f.grid, mean[None], sd[None]))
    assert m1 == m  # a one-layer volume is that layer's map
    assert "mae_final_layers" not in metrics_summary([metrics_row(0.0, "a", m, 1, 0.0)], "a")
    assert prior_metrics(f) == {"mae_prior": mae_c(f.truth_c, f.prior_c, f.grid.land),
                                "rmse_prior": rmse_c(f.truth_c, f.prior_c, f.grid.land)}
