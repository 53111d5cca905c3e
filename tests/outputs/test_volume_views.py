"""3-D baselines and views: the one-depth and yo-yo lawnmowers at equal distance, the figures of
a volume run folder (layers, sections, profiles) and its per-layer numbers in report and compare."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from demo_run import write_demo_run
from PIL import Image

from auvsampler.agent.core import STOP_ROUTE_DONE, DecisionCore
from auvsampler.analysis.compare import comparison_row, format_table, json_rows
from auvsampler.analysis.depth_views import (
    fig_profiles,
    fig_sections,
    section_c,
    track_distance_m,
)
from auvsampler.analysis.layer_maps import fig_layers, layer_figure_names, layer_groups
from auvsampler.analysis.plots import render_figures
from auvsampler.analysis.report import build_report
from auvsampler.cli import main
from auvsampler.depth_profile import DepthPlan
from auvsampler.gp import ExponentialKernel, GridGP
from auvsampler.grid import MissionGrid
from auvsampler.mission.assembly import resolve_vehicles
from auvsampler.mission.config import ConfigError, mission_to_toml
from auvsampler.mission.config_parse import mission_from_dict
from auvsampler.mission.lawnmower import lawnmower_yoyo_m, route_length_m
from auvsampler.mission.metrics import field_metrics, layer_mae_c, mae_c, rmse_c
from auvsampler.mission.summary import metrics_summary
from auvsampler.runs.reader import RunFolder
from auvsampler.runs.writer import RunWriter

DEPTHS_M = (0.5, 2.0, 5.0, 10.0, 15.0, 20.0)
VOLUME_GRID = MissionGrid(63.47, 7.52, 20, 16, 200.0, depths_m=DEPTHS_M)
HOURS = 2.0


def _lawnmowers(**grid: object) -> dict:
    return {
        "name": "volume-lawnmowers", "duration_h": HOURS, "grid": {"nx": 20, "ny": 16, **grid},
        "vehicles": [
            {"name": "flat", "start_cell": [0, 0], "preplanned": "lawnmower", "depth_m": 2.0},
            {"name": "yoyo", "start_cell": [0, 15], "preplanned": "lawnmower",
             "lawnmower_depth": "yoyo"},
        ],
    }


def _waypoints(settings, grid: MissionGrid) -> list:
    """Every waypoint a decision core gives for the vehicle's route, in order."""
    prior = np.full(grid.volume_shape, 7.0)
    model = GridGP(grid, prior, ExponentialKernel(0.01, 2000.0), vertical_range_m=10.0)
    core = DecisionCore(name=settings.name, grid=grid, model=model, planner=None,
                        depth_m=settings.depth_m, speed_m_s=settings.speed_m_s,
                        noise_var_c2=1e-6, start_cell=settings.start_cell, route=settings.route,
                        route_yoyo_m=settings.route_yoyo_m)
    out = [core.start(0.0)]
    while (wp := core.waypoint_reached(float(len(out)))) is not None:
        out.append(wp)
    assert core.stop_reason == STOP_ROUTE_DONE
    return out


def test_yoyo_lawnmower_flies_the_same_route_over_the_layers() -> None:
    mission = mission_from_dict(_lawnmowers(depths_m=list(DEPTHS_M)))
    assert [v.lawnmower_depth for v in mission.vehicles] == ["layer", "yoyo"]
    flat, yoyo = resolve_vehicles(mission, VOLUME_GRID, HOURS * 3600.0)
    assert flat.route_yoyo_m is None and yoyo.route_yoyo_m == (0.5, 20.0)
    flat_wps, yoyo_wps = _waypoints(flat, VOLUME_GRID), _waypoints(yoyo, VOLUME_GRID)
    assert all(w.depth_plan == DepthPlan(2.0, None, 2.0) for w in flat_wps)
    assert all(w.depth_plan.yoyo_m == (0.5, 20.0) for w in yoyo_wps)
    assert [w.cell for w in yoyo_wps] == list(yoyo.route)
    # the same pattern on each half, at equal distance: the yo-yo changes depth only
    assert flat.budget_m == yoyo.budget_m
    size = VOLUME_GRID.cell_size_m
    flat_m = route_length_m(flat.start_cell, [w.cell for w in flat_wps], size)
    yoyo_m = route_length_m(yoyo.start_cell, [w.cell for w in yoyo_wps], size)
    assert flat_m == pytest.approx(yoyo_m) and 0.9 * flat.budget_m < flat_m <= flat.budget_m
    assert [c[0] for c in flat.route] == [c[0] for c in yoyo.route]


SIM_MISSION = """
name = "volume-lawnmowers"
duration_h = 1.0

[grid]
nx = 16
ny = 16
depths_m = [0.5, 2.0, 5.0, 10.0]

[gp]
learning = "off"
amplitude = "none"
vertical_range_m = 10.0
backend = "dense"

[[vehicles]]
name = "flat"
start_cell = [0, 0]
depth_m = 2.0
preplanned = "lawnmower"

[[vehicles]]
name = "yoyo"
start_cell = [0, 15]
preplanned = "lawnmower"
lawnmower_depth = "yoyo"
"""


def test_simulated_yoyo_lawnmower_maps_every_layer_at_the_same_distance(tmp_path) -> None:
    mission = tmp_path / "mission.toml"
    mission.write_text(SIM_MISSION)
    assert main(["sim", str(mission), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    run = RunFolder.load(tmp_path / "run")
    per_vehicle = run.summary["per_vehicle"]
    flat_m, yoyo_m = per_vehicle["flat"]["distance_m"], per_vehicle["yoyo"]["distance_m"]
    assert yoyo_m == pytest.approx(flat_m, rel=0.01) and flat_m > 4000.0
    layers = {v: set(run.cells.select("vehicle", v)["layer"].tolist()) for v in ("flat", "yoyo")}
    assert layers == {"flat": {1}, "yoyo": {0, 1, 2, 3}}
    assert len(run.summary["mae_final_layers"]) == 4


def test_yoyo_plan_of_the_layers() -> None:
    assert lawnmower_yoyo_m(DEPTHS_M, "yoyo") == (0.5, 20.0)
    assert lawnmower_yoyo_m(DEPTHS_M, "layer") is None
    with pytest.raises(ValueError, match="layer, yoyo"):
        lawnmower_yoyo_m(DEPTHS_M, "deep")


def test_lawnmower_depth_config_is_checked_and_round_trips() -> None:
    mission = mission_from_dict(_lawnmowers(depths_m=list(DEPTHS_M)))
    again = mission_from_dict(tomllib.loads(mission_to_toml(mission)))
    assert [v.lawnmower_depth for v in again.vehicles] == ["layer", "yoyo"]
    one_layer = _lawnmowers()
    one_layer["vehicles"][1]["lawnmower_depth"] = "layer"
    text = mission_to_toml(mission_from_dict(one_layer))
    assert "lawnmower_depth" not in text  # the default is not written: config.toml as before
    bad = [
        (_lawnmowers(), "needs a grid of several depth layers"),
        (_lawnmowers(depths_m=[0.5, 5.0]), "must be one of layer, yoyo"),
        (_lawnmowers(depths_m=[0.5, 5.0]), "applies to preplanned"),
    ]
    bad[1][0]["vehicles"][1]["lawnmower_depth"] = "zigzag"
    del bad[2][0]["vehicles"][1]["preplanned"]
    for raw, words in bad:
        with pytest.raises(ConfigError, match=words):
            mission_from_dict(raw)


# -- a synthetic volume run folder --------------------------------------------------------------
def write_volume_run(path: Path, depths_m: tuple[float, ...] = DEPTHS_M, nx: int = 20,
                     ny: int = 16) -> Path:
    """Two vehicles over a volume whose deeper layers lose the shallow corner to the bottom:
    one holds 2 m, one yo-yos over the layers; GP-like snapshots that approach the truth."""
    rng = np.random.default_rng(3)
    n_layers = len(depths_m)
    layer_land = np.zeros((n_layers, nx, ny), bool)
    for k in range(n_layers):
        layer_land[k, nx - 2 - k:, ny - 2 - k:] = True  # a slope: deeper, more bottom
    grid = MissionGrid(63.47, 7.52, nx, ny, 200.0, depths_m=depths_m, layer_land=layer_land)
    east, north = grid.cell_east_north_m(*np.indices(grid.shape))
    depth = np.asarray(depths_m, float)[:, None, None]
    prior = 8.0 - 0.08 * depth + 0.05 * north / 1000.0 + 0.0 * east
    truth = prior + 0.3 * np.exp(-((east / 1000.0) ** 2 + (north / 1000.0) ** 2) - depth / 8.0)
    truth = truth + rng.normal(0.0, 0.005, truth.shape)
    prior, truth = np.where(layer_land, np.nan, prior), np.where(layer_land, np.nan, truth)
    duration_s, step_s = 3600.0, 10.0
    times = np.arange(0.0, duration_s + step_s, step_s)
    paths = {  # east-west lines, one vehicle in each half
        "auv-flat": (np.linspace(-1800, 1800, times.size), np.full(times.size, -800.0),
                     np.full(times.size, 2.0)),
        "auv-yoyo": (np.linspace(1800, -1800, times.size), np.full(times.size, 800.0),
                     depths_m[0] + (depths_m[-1] - depths_m[0])
                     * np.abs(((times / 300.0) % 2.0) - 1.0)),
    }
    snaps = np.linspace(0.0, duration_s, 4)
    rows: list[dict] = []

    with RunWriter(path) as w:
        w.write_config('name = "volume-demo"\n\n[communication]\nmode = "perfect"\n')
        w.write_fields(grid, prior, truth, truth_time_posix_s=1452729600.0)
        for name, (e, n, d) in paths.items():
            lat, lon = grid.east_north_m_to_latlon(e, n)
            ix, iy = grid.cell_of_east_north(e, n)
            for k, t in enumerate(times):
                layer = grid.layer_of_depth(float(d[k]))
                value = float(truth[layer, ix[k], iy[k]]) + rng.normal(0.0, 0.003)
                w.add_sample(float(t), name, float(lat[k]), float(lon[k]), float(d[k]),
                             float(e[k]), float(n[k]), int(ix[k]), int(iy[k]), value,
                             layer=layer)
                if k % 3 == 0:
                    w.add_track(float(t), name, float(lat[k]), float(lon[k]), float(e[k]),
                                float(n[k]), float(d[k]))
            w.add_cell(duration_s, name, f"{name}/0", int(ix[0]), int(iy[0]), 7.5, 1e-4, 9)
        for j, t in enumerate(snaps):
            weight = j / (len(snaps) - 1)
            for model in ("combined", *paths):
                mean = prior + (0.9 if model == "combined" else 0.7) * weight * (truth - prior)
                sd = np.where(layer_land, np.nan, 0.05 * (1.2 - weight))
                w.add_snapshot(float(t), model, mean, sd)
                metrics = field_metrics(truth, mean, sd, land=layer_land)
                w.add_metrics(float(t), model, **metrics, cells_sampled=10 * j,
                              distance_m=3600.0 * weight)
                rows.append({"time_s": float(t), "model": model, **metrics})
        per_vehicle = {v: {**metrics_summary(rows, v), "distance_m": 3600.0} for v in paths}
        w.write_summary({
            "scenario": "volume-demo", "vehicles": list(paths), "sim_seconds": duration_s,
            "mae_prior": mae_c(truth, prior, layer_land),
            "rmse_prior": rmse_c(truth, prior, layer_land),
            "mae_prior_layers": layer_mae_c(truth, prior, layer_land),
            **metrics_summary(rows, "combined"), "per_vehicle": per_vehicle,
        })
    return path


# -- figures ------------------------------------------------------------------------------------
ONE_LAYER_FIGURES = {"fields", "samples", "tracks", "prediction", "sd", "error", "metrics",
                     "measured", "calibration"}
VOLUME_FIGURES = ONE_LAYER_FIGURES | {"layers", "sections", "profiles"}


@pytest.fixture(scope="module")
def volume_run(tmp_path_factory) -> Path:
    return write_volume_run(tmp_path_factory.mktemp("runs") / "volume")


@pytest.fixture(scope="module")
def one_layer_run(tmp_path_factory) -> Path:
    return write_demo_run(tmp_path_factory.mktemp("runs") / "demo")


def _png_size(path: Path) -> tuple[int, int]:
    with Image.open(path) as im:
        assert im.format == "PNG"
        colours = im.convert("RGB").getcolors(maxcolors=1_000_000)
        assert colours is not None and len(colours) > 50, f"{path.name} looks blank"
        return im.size


def test_plot_writes_the_volume_figures(volume_run, tmp_path) -> None:
    args = ["plot", str(volume_run), "--out", str(tmp_path), "--dpi", "60", "--animate"]
    assert main(args) == 0
    assert {p.stem for p in tmp_path.glob("*.png")} == VOLUME_FIGURES
    with Image.open(tmp_path / "mission.gif") as im:  # the first layer, one frame a snapshot
        assert im.n_frames == 4
    for path in tmp_path.glob("*.png"):
        assert path.stat().st_size > 10_000, f"{path.name} is suspiciously small"
        assert min(_png_size(path)) >= 250
    width, height = _png_size(tmp_path / "layers.png")
    assert height > 1.3 * width  # six rows of three maps
    assert _png_size(tmp_path / "sections.png")[0] > _png_size(tmp_path / "sections.png")[1]


def test_volume_figures_show_every_layer_and_the_depths_sampled(volume_run) -> None:
    run = RunFolder.load(volume_run)
    layers = fig_layers(run)
    titles = [ax.get_title() for ax in layers.axes]
    for depth in ("0.5 m", "2 m", "20 m"):
        assert f"truth at {depth}" in titles
        assert any(t.startswith(f"estimate at {depth}, MAE ") for t in titles)
    assert len(fig_layers(run, range(4, 6)).axes) == 2 * 3 + 2 * 2  # maps and colour bars
    sections = fig_sections(run)
    assert [ax.get_title() for ax in sections.axes[:4]] == [
        "auv-flat: estimate", "auv-flat: truth", "auv-yoyo: estimate", "auv-yoyo: truth"]
    yoyo = sections.axes[2]
    depths = yoyo.collections[0].get_offsets()[:, 1]  # the samples at their depths
    assert depths.min() == pytest.approx(0.5, abs=0.1) and depths.max() == pytest.approx(20, 0.1)
    assert yoyo.get_ylim()[0] > yoyo.get_ylim()[1]  # depth grows down
    profiles = fig_profiles(run)
    assert profiles.axes[0].get_title() == "auv-flat: 361 samples"
    figures = render_figures(run)
    assert "at 0.5 m" in figures["fields"].get_suptitle()  # the maps are of the first layer
    assert "at 0.5 m" in figures["prediction"].get_suptitle()


def test_many_layers_are_split_over_figures() -> None:
    assert layer_figure_names(6) == ["layers"]
    assert layer_figure_names(14) == ["layers-0-5", "layers-6-11", "layers-12-13"]
    assert [list(g) for g in layer_groups(8)] == [[0, 1, 2, 3, 4, 5], [6, 7]]


def test_a_section_is_linear_between_layers_and_stops_at_the_bottom() -> None:
    grid = MissionGrid(63.47, 7.52, 3, 1, 100.0, depths_m=(0.0, 10.0, 20.0))
    volume = np.array([[[1.0], [1.0], [1.0]], [[2.0], [3.0], [2.0]],
                       [[4.0], [np.nan], [4.0]]])  # the middle cell's bottom is above 20 m
    east, north = grid.cell_east_north_m(np.arange(3), np.zeros(3, int))
    values = section_c(grid, volume, east, north, np.array([0.0, 5.0, 10.0, 15.0, 20.0]))
    np.testing.assert_allclose(values[:, 0], [1.0, 1.5, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(values[:3, 1], [1.0, 2.0, 3.0])
    assert np.isnan(values[3:, 1]).all()
    off = section_c(grid, volume, np.array([1e4]), np.array([0.0]), np.array([5.0]))
    assert np.isnan(off).all()
    np.testing.assert_allclose(track_distance_m(np.array([0.0, 3.0, 3.0]),
                                                np.array([0.0, 4.0, 0.0])), [0.0, 5.0, 9.0])


def test_one_layer_runs_draw_the_figures_they_drew(one_layer_run) -> None:
    figures = render_figures(RunFolder.load(one_layer_run))
    assert set(figures) == ONE_LAYER_FIGURES | {"salinity"}
    # a synthetic run names no ocean data file to read salinity from
    assert "names no ocean data file" in figures.pop("salinity")
    assert all(not isinstance(f, str) for f in figures.values())
    assert " at " not in figures["fields"].get_suptitle()


# -- report and compare -------------------------------------------------------------------------
def test_report_has_the_volume_and_each_layers_mae(volume_run, one_layer_run) -> None:
    run = RunFolder.load(volume_run)
    page = build_report(run, dpi=30)
    final = run.summary["mae_final_layers"]
    assert len(final) == 6 and "Depth layers" in page
    assert "MAE at the end, over the volume" in page
    assert f"{run.summary['mae_final']:.5f}" in page
    for k, mae in enumerate(final):
        assert f"<td class=\"num\">{DEPTHS_M[k]:g}</td>" in page
        assert f"{mae:.5f}" in page
        assert f"{run.summary['per_vehicle']['auv-yoyo']['mae_final_layers'][k]:.5f}" in page
    for name in ("layers", "sections", "profiles"):
        assert f'id="fig-{name}"' in page
    flat = build_report(RunFolder.load(one_layer_run), dpi=30)
    assert "Depth layers" not in flat and "over the volume" not in flat


def test_compare_has_the_final_mae_of_each_layer(volume_run, one_layer_run) -> None:
    volume, flat = RunFolder.load(volume_run), RunFolder.load(one_layer_run)
    row = comparison_row(volume)
    assert row["layer_depths_m"] == list(DEPTHS_M)
    assert row["mae_final_layers_c"] == pytest.approx(volume.summary["mae_final_layers"])
    assert row["mae_final_c"] == pytest.approx(volume.summary["mae_final"])
    table = format_table([row, comparison_row(flat)])
    header, _, volume_line, flat_line = table.splitlines()
    assert header.split("  ")[-1].strip() == "MAE 20 m [\N{DEGREE SIGN}C]"
    assert volume_line.split()[-6:] == [f"{m:.5f}" for m in row["mae_final_layers_c"]]
    assert flat_line.split()[-6:] == ["-"] * 6
    flat_row = comparison_row(flat)
    assert "mae_final_layers_c" not in flat_row
    only_flat = format_table([flat_row]).splitlines()[0]
    assert only_flat.endswith("truth") and "MAE 0.5 m" not in only_flat  # no layer column
    json.dumps(json_rows([row, flat_row]), allow_nan=False)


def test_the_surface_maps_of_a_volume_use_the_surface_colour_range(volume_run) -> None:
    """The first layer's maps would be washed out on the whole volume's range."""
    run = RunFolder.load(volume_run)
    figures = render_figures(run)
    volume = (float(np.nanmin(run.truth_c)), float(np.nanmax(run.truth_c)))
    first = run.truth_c[0][np.isfinite(run.truth_c[0])]
    low, high = figures["samples"].axes[-1].get_ylim()  # the colour bar
    assert low <= first.min() and high >= first.max()
    assert high - low < 0.8 * (volume[1] - volume[0])
    section_low, section_high = figures["sections"].axes[-1].get_ylim()
    assert section_low <= volume[0] and section_high >= volume[1]  # sections: every layer


def test_layers_show_each_layers_error_on_one_scale(volume_run) -> None:
    run = RunFolder.load(volume_run)
    fig = fig_layers(run)
    titles = [ax.get_title() for ax in fig.axes]
    errors = [ax for ax in fig.axes if ax.get_title().startswith("error at ")]
    assert len(errors) == run.grid.n_layers
    assert all("mean sd" in ax.get_title() for ax in errors)
    limits = {tuple(ax.images[0].get_clim()) for ax in errors}
    assert len(limits) == 1 and next(iter(limits))[0] == -next(iter(limits))[1]
    t, mean, _ = run.snapshots.last("combined")
    k = 2
    shown = errors[k].images[0].get_array()
    expected = (mean[k] - run.truth_c[k])
    assert np.nanmax(np.abs(shown)) == pytest.approx(np.nanmax(np.abs(expected)), rel=1e-6)
    assert not any(t.startswith("sd at") for t in titles)


def test_a_long_track_is_cut_into_stretches_with_sparse_dots() -> None:
    from auvsampler.analysis.depth_views import SECTION_SAMPLES, section_windows

    assert section_windows(75_000.0) == [(0.0, 15_000.0), (15_000.0, 30_000.0),
                                         (30_000.0, 45_000.0), (45_000.0, 60_000.0),
                                         (60_000.0, 75_000.0)]
    assert section_windows(4_000.0) == [(0.0, 4_000.0)]
    assert SECTION_SAMPLES <= 500  # dots on the section, not a carpet over it


def test_sections_show_the_map_unveiled(volume_run) -> None:
    """Nothing white is laid over a section: its colours are the colour bar's."""
    fig = fig_sections(RunFolder.load(volume_run))
    ax = fig.axes[0]
    assert not [line for line in ax.get_lines() if line.get_color() == "white"]
    assert len(ax.collections[0].get_offsets()) <= 400


def test_profiles_show_the_error_per_layer_of_the_prior_and_the_estimate(volume_run) -> None:
    run = RunFolder.load(volume_run)
    fig = fig_profiles(run)
    ax_e = next(ax for ax in fig.axes if ax.get_title() == "error per layer")
    lines = {line.get_label(): line for line in ax_e.get_lines()}
    _, mean, _ = run.snapshots.last("combined")
    land = run.grid.layer_land
    np.testing.assert_allclose(lines["prior"].get_xdata(),
                               layer_mae_c(run.truth_c, run.prior_c, land))
    np.testing.assert_allclose(lines["final estimate (combined)"].get_xdata(),
                               layer_mae_c(run.truth_c, mean, land))
    np.testing.assert_allclose(lines["prior"].get_ydata(), run.grid.depths_m)
