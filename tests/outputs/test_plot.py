"""Every post-mission figure renders from a small run folder, and the plot command works."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pytest
from demo_run import write_demo_run
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

from auvsampler.analysis import field_maps, metrics_figure, plots, track_maps
from auvsampler.analysis.animate import animate_run
from auvsampler.analysis.style import temperature_cmap
from auvsampler.cli import main
from auvsampler.runs.layout import FIELDS_FILE, SNAPSHOTS_FILE
from auvsampler.runs.reader import RunFolder

ROOT = Path(__file__).resolve().parents[2]
ALL_FIGURES = {"fields", "samples", "tracks", "prediction", "sd", "error", "metrics", "measured",
               "calibration"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return write_demo_run(tmp_path_factory.mktemp("runs") / "demo", n_snapshots=3)


def _assert_real_png(path: Path, min_px: int = 400) -> None:
    assert path.stat().st_size > 10_000, f"{path.name} is suspiciously small"
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert min(im.size) >= min_px
        colours = im.convert("RGB").getcolors(maxcolors=1_000_000)
        assert colours is not None and len(colours) > 50, f"{path.name} looks blank"


@pytest.fixture(scope="module")
def plotted(run_dir, tmp_path_factory) -> tuple[Path, str]:
    """`auvsampler plot RUN_DIR --out DIR --animate`, run once for the tests below."""
    out = tmp_path_factory.mktemp("figs")
    args = ["plot", str(run_dir), "--out", str(out), "--dpi", "70", "--animate"]
    assert main(args) == 0
    return out


def test_every_figure_is_written(plotted):
    assert {p.stem for p in plotted.glob("*.png")} == ALL_FIGURES
    for path in plotted.glob("*.png"):
        _assert_real_png(path, min_px=300)


def test_plot_command_writes_the_animation(plotted):
    with Image.open(plotted / "mission.gif") as im:
        assert im.format == "GIF" and im.n_frames == 3  # one frame per snapshot


def test_temperature_maps_share_one_colour_scale(run_dir):
    run = RunFolder.load(run_dir)
    limits = set()
    for make in (field_maps.fig_fields, field_maps.fig_prediction, track_maps.fig_tracks):
        fig = make(run)
        for ax in fig.axes:
            for im in ax.images:
                if im.cmap.name == temperature_cmap().name:  # not the land overlay
                    limits.add((im.norm.vmin, im.norm.vmax))
    assert len(limits) == 1  # fields (2 panels), predictions (3) and tracks: one scale
    vmin, vmax = limits.pop()
    truth = run.truth_c[np.isfinite(run.truth_c)]
    assert vmin <= truth.min() and vmax >= truth.max()


def test_error_map_is_centred_on_zero(run_dir):
    fig = field_maps.fig_error(RunFolder.load(run_dir))
    norm = fig.axes[0].images[0].norm
    assert norm.vmin == pytest.approx(-norm.vmax) and norm.vmax > 0


def test_metrics_figure_has_a_line_per_model(run_dir):
    run = RunFolder.load(run_dir)
    fig = metrics_figure.fig_metrics(run)
    labels = [line.get_label() for line in fig.axes[0].get_lines()]
    assert "combined (all vehicles)" in labels
    assert {f"onboard {v}" for v in run.vehicles} <= set(labels)
    assert "prior" in labels


def test_animation_at_another_frame_rate(run_dir, tmp_path):
    path = animate_run(RunFolder.load(run_dir), tmp_path / "m.gif", fps=2.0, progress=False,
                       dpi=40)
    with Image.open(path) as im:
        assert im.n_frames == 3 and im.info["duration"] == 500
    with pytest.raises(ValueError, match="format"):
        animate_run(RunFolder.load(run_dir), tmp_path / "m.avi", fmt="avi")


def test_mp4_without_ffmpeg_is_a_clear_error(run_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    rc = main(["plot", str(run_dir), "--out", str(tmp_path), "--animate", "--format", "mp4"])
    assert rc == 1 and "ffmpeg" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # failed before drawing anything


def test_missing_run_folder(tmp_path, capsys):
    assert main(["plot", str(tmp_path / "absent")]) == 2
    assert "absent does not exist" in capsys.readouterr().err


def test_real_mission_without_truth_or_snapshots(tmp_path, capsys):
    run_dir = write_demo_run(tmp_path / "r", nx=8, ny=8, n_snapshots=2, legs=3)
    with np.load(run_dir / FIELDS_FILE) as f:
        fields = {k: f[k] for k in f.files}
    fields["truth_c"] = np.full_like(fields["truth_c"], np.nan)
    np.savez(run_dir / FIELDS_FILE, **fields)
    (run_dir / SNAPSHOTS_FILE).unlink()
    result = plots.save_figures(RunFolder.load(run_dir), tmp_path / "f", dpi=50)
    assert set(result.skipped) == {"prediction", "sd", "error", "calibration", "salinity"}
    assert "names no ocean data file" in result.skipped["salinity"]
    assert "no GP snapshot" in result.skipped["prediction"]
    assert {"fields", "tracks", "samples", "metrics"} <= set(result.written)
    assert main(["plot", str(run_dir), "--out", str(tmp_path / "g"), "--animate"]) == 2
    assert "no GP snapshot" in capsys.readouterr().err
    assert not (tmp_path / "g").exists()  # refused before anything was drawn


def test_seed_style_script_wrapper_defaults_to_run_dir_figures(tmp_path, capsys):
    run_dir = write_demo_run(tmp_path / "r", nx=8, ny=6, n_snapshots=2, legs=3)
    spec = importlib.util.spec_from_file_location("plot_mission", ROOT / "scripts" /
                                                  "plot_mission.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main([str(run_dir), "--dpi", "40"]) == 0
    assert {p.stem for p in (run_dir / "figures").glob("*.png")} == ALL_FIGURES
    assert str(run_dir / "figures" / "fields.png") in capsys.readouterr().out


def test_tracks_show_sampled_cells_above_the_lines_and_maps_carry_lat_lon(run_dir):
    run = RunFolder.load(run_dir)
    fig = track_maps.fig_tracks(run)
    ax = fig.axes[0]
    track_z = max(line.get_zorder() for line in ax.get_lines() if line.get_label() in run.vehicles)
    outlines = [c for c in ax.collections if c.get_facecolor().size == 0
                or not c.get_facecolor()[:, 3].any()]
    assert outlines and min(c.get_zorder() for c in outlines) > track_z
    axes = {child.get_label() for child in ax.child_axes}
    assert {"longitude axis", "latitude axis"} <= axes
    top = next(c for c in ax.child_axes if c.get_label() == "longitude axis")
    FigureCanvasAgg(fig).draw()  # secondary axes take their limits when drawn
    west_deg, east_deg = top.get_xlim()  # the top axis counts degrees of longitude
    assert west_deg < run.grid.centre_lon_deg < east_deg
    assert east_deg - west_deg == pytest.approx(
        run.grid.nx * run.grid.cell_size_m / (111_320 * np.cos(np.radians(63.95))), rel=0.01)


def test_samples_have_a_legend_per_vehicle_with_start_and_end(run_dir):
    run = RunFolder.load(run_dir)
    fig = track_maps.fig_samples(run)
    labels = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert labels == [*run.vehicles, "start", "end"]
    markers = [line.get_marker() for line in fig.axes[0].get_lines()]
    assert markers.count("o") == len(run.vehicles) and markers.count("^") == len(run.vehicles)


def test_tracks_of_an_actor_count_its_own_cells_apart_from_its_peers(run_dir, tmp_path):
    """An actor's run holds its peers' cells but only its own track: the title counts the
    cells it outlines, and the peers' apart."""
    import csv
    import json

    actor = tmp_path / "actor"
    shutil.copytree(run_dir, actor)
    for name in ("tracks.csv", "samples.csv"):
        with open(actor / name, newline="") as f:
            rows = list(csv.reader(f))
        vehicle = rows[0].index("vehicle")
        with open(actor / name, "w", newline="") as f:
            csv.writer(f).writerows([rows[0], *(r for r in rows[1:] if r[vehicle] == "lauv-1")])
    summary = json.loads((actor / "summary.json").read_text())
    summary["vehicles"] = ["lauv-1"]  # as an actor writes it: its own vehicle
    (actor / "summary.json").write_text(json.dumps(summary))
    run = RunFolder.load(actor)
    assert run.vehicles == ["lauv-1"]
    cells = run.cells
    own = {(int(a), int(b)) for a, b, v in zip(cells["ix"], cells["iy"], cells["vehicle"],
                                                strict=True) if v == "lauv-1"}
    peers = {(int(a), int(b)) for a, b, v in zip(cells["ix"], cells["iy"], cells["vehicle"],
                                                  strict=True) if v != "lauv-1"}
    assert own and peers
    title = track_maps.fig_tracks(run).axes[0].get_title()
    assert f"{len(own)} cells sampled, {len(peers)} received from peers" in title


def test_measured_temperature_is_drawn_per_vehicle_against_time(run_dir):
    from auvsampler.analysis.check_figures import fig_measured

    run = RunFolder.load(run_dir)
    fig = fig_measured(run)
    panels = [ax for ax in fig.axes if ax.get_title(loc="left")]
    assert [ax.get_title(loc="left").split(":")[0] for ax in panels] == run.vehicles
    for ax, vehicle in zip(panels, run.vehicles, strict=True):
        rows = run.samples.select("vehicle", vehicle)
        (line,) = ax.get_lines()
        np.testing.assert_allclose(line.get_xdata(), rows["time_s"] / 3600.0)
        np.testing.assert_allclose(line.get_ydata(), rows["value_c"])


def test_calibration_compares_the_final_map_with_the_truth_and_its_sd(run_dir):
    from auvsampler.analysis.check_figures import fig_calibration

    run = RunFolder.load(run_dir)
    t, mean, sd = run.snapshots.last("combined")
    ok = np.isfinite(mean) & np.isfinite(run.truth_c) & (sd > 0)
    z = (mean[ok] - run.truth_c[ok]) / sd[ok]
    fig = fig_calibration(run)
    left, right = fig.axes
    one_to_one = next(line for line in left.get_lines() if line.get_label() == "1:1")
    x, y = one_to_one.get_data()
    np.testing.assert_allclose(x, y)
    assert f"{int(ok.sum()):,} sea cells" in left.get_title()
    assert f"{100 * np.mean(np.abs(z) <= 1):.0f} % within 1 sd" in right.get_title()
    no_truth = RunFolder.load(run_dir)
    no_truth.truth_c = np.full_like(no_truth.truth_c, np.nan)
    with pytest.raises(plots.NothingToPlotError, match="no true field"):
        fig_calibration(no_truth)


def test_the_metrics_legend_sits_below_the_panels_not_over_the_prior_line(run_dir):
    fig = metrics_figure.fig_metrics(RunFolder.load(run_dir))
    assert all(ax.get_legend() is None for ax in fig.axes[:3])
    (legend,) = fig.legends
    assert "prior" in [t.get_text() for t in legend.get_texts()]
    FigureCanvasAgg(fig).draw()
    box = legend.get_window_extent()
    assert box.y1 <= min(ax.get_window_extent().y0 for ax in fig.axes)  # under every panel


def test_the_final_sd_map_is_titled_as_final(run_dir):
    fig = field_maps.fig_sd(RunFolder.load(run_dir))
    assert "final GP uncertainty" in fig.get_suptitle()
    assert "so far" not in fig.get_suptitle()
