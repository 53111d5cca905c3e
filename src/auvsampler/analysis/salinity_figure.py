"""Salinity where the ocean data file has it: the water the vehicles sampled, read again from
the mission's files (the vehicles map temperature only). A map of the truth water's salinity
at the first depth layer with the tracks over it, and the salinity along each vehicle's track
against mission time, at each sample's position, depth and ocean-model time."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from auvsampler.analysis.map_layout import add_colorbar
from auvsampler.analysis.plot_data import NothingToPlotError, title_prefix
from auvsampler.analysis.style import draw_map, salinity_cmap, vehicle_colour
from auvsampler.analysis.track_maps import draw_tracks
from auvsampler.mission import ConfigError, MissionConfig, OceanTime, load_mission, open_truth_field
from auvsampler.runs import CONFIG_FILE, RunFolder
from oceanserver import FieldFormatError, OceanField, open_field

SALINITY = "salinity"
MAX_TRACK_POINTS = 4_000
"""Samples per vehicle read for the along-track panel (evenly spread over the mission)."""


@dataclass
class RunSalinity:
    """The salinity of a run's truth water: ``map_values`` ``(nx, ny)`` at the first layer and the
    truth time (NaN on land), and per vehicle the mission times (s), salinity and depths (m) of
    its samples.
    ``units`` is the data file's unit text."""

    units: str
    depth_m: float
    map_values: np.ndarray
    along_track: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]


def _mission_of(run: RunFolder) -> MissionConfig:
    path = run.path / CONFIG_FILE
    if not run.config_text or "data" not in run.config:
        raise NothingToPlotError(f"{CONFIG_FILE} names no ocean data file")
    try:
        return load_mission(path)
    except ConfigError as exc:
        raise NothingToPlotError(f"{CONFIG_FILE} cannot be read as a mission ({exc})") from None


def _open_fields(mission: MissionConfig) -> tuple[OceanField, OceanField]:
    data_path = mission.data.path(mission.base_dir)
    if not data_path.exists():
        raise NothingToPlotError(f"the ocean data file {data_path} is not on this machine")
    try:
        forecast = open_field(data_path)
        truth = open_truth_field(mission, forecast)
    except (FieldFormatError, ConfigError, OSError) as exc:
        raise NothingToPlotError(f"the ocean data cannot be read again ({exc})") from None
    if SALINITY not in truth.variables:
        raise NothingToPlotError(f"the ocean data file {truth.path.name} has no salinity")
    return forecast, truth


def run_salinity(run: RunFolder) -> RunSalinity:
    """Read the salinity of the water the run's vehicles sampled; NothingToPlotError (naming
    the reason) for a run without a readable data file or a file without salinity."""
    if run.truth_time_posix_s is None:
        raise NothingToPlotError("the run holds no truth time")
    mission = _mission_of(run)
    forecast, truth = _open_fields(mission)
    try:
        depth_m = float(run.grid.depths_m[0])
        lat, lon = run.grid.cell_centres_latlon()
        res = truth.sample([SALINITY], lat, lon, depth_m, run.truth_time_posix_s)
        map_values = np.asarray(res.values[SALINITY], float).reshape(run.grid.shape)
        map_values[run.grid.land] = np.nan
        ocean_time = OceanTime(SimpleNamespace(
            mission=mission, field=forecast,
            fields=SimpleNamespace(truth_time_posix_s=run.truth_time_posix_s)))
        along: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for vehicle in run.vehicles:
            rows = run.samples.select("vehicle", vehicle)
            if not len(rows):
                continue
            pick = np.unique(np.linspace(0, len(rows) - 1, MAX_TRACK_POINTS).astype(int))
            t_s = np.asarray(rows["time_s"], float)[pick]
            got = truth.sample([SALINITY], np.asarray(rows["lat_deg"], float)[pick],
                               np.asarray(rows["lon_deg"], float)[pick],
                               np.asarray(rows["depth_m"], float)[pick], ocean_time(t_s))
            sample_depth_m = np.asarray(rows["depth_m"], float)[pick]
            along[vehicle] = (t_s, np.asarray(got.values[SALINITY], float), sample_depth_m)
    finally:
        for f in {id(getattr(f, "wrapped", f)): getattr(f, "wrapped", f)
                  for f in (forecast, truth)}.values():
            f.close()
    if not np.isfinite(map_values).any():
        raise NothingToPlotError("the ocean data file has no salinity on the mission grid")
    return RunSalinity(truth.units.get(SALINITY, ""), depth_m, map_values, along)


def _utc(posix_s: float | None) -> str:
    if posix_s is None:
        return "the truth time"
    return dt.datetime.fromtimestamp(posix_s, dt.UTC).strftime("%Y-%m-%d %H:%M UTC")


def fig_salinity(run: RunFolder) -> Figure:
    """The truth water's salinity on the grid with the tracks, and along each track in time."""
    sal = run_salinity(run)
    vehicles = [v for v in run.vehicles if v in sal.along_track]
    unit = f" [{sal.units}]" if sal.units else ""
    rows = max(1, len(vehicles))
    fig = Figure(figsize=(11.0, max(4.8, 1.0 + 1.9 * rows)), layout="constrained")
    spec = fig.add_gridspec(rows, 2, width_ratios=(1.0, 1.1))
    ax_map = fig.add_subplot(spec[:, 0])
    finite = sal.map_values[np.isfinite(sal.map_values)]
    values_all = [finite] + [s[np.isfinite(s)] for _, s, _ in sal.along_track.values()]
    pooled = np.concatenate(values_all)
    norm = Normalize(float(pooled.min()), float(max(pooled.max(), pooled.min() + 1e-6)))
    image = draw_map(ax_map, run.grid, sal.map_values, cmap=salinity_cmap(), norm=norm,
                     title=f"truth water at {sal.depth_m:g} m, {_utc(run.truth_time_posix_s)}")
    lines = draw_tracks(ax_map, run)
    if lines:
        ax_map.legend(handles=lines, loc="lower left", fontsize="x-small", framealpha=0.85)
    add_colorbar(fig, image, ax_map, f"salinity{unit}")
    volume = run.grid.n_layers > 1
    depth_max = max([1.0] + [float(np.nanmax(d)) for _, _, d in sal.along_track.values()])
    first, dots, right = None, None, []
    for k, vehicle in enumerate(vehicles):
        ax = fig.add_subplot(spec[k, 1], sharex=first, sharey=first)
        first = first or ax
        t_s, values, depth_m = sal.along_track[vehicle]
        if volume:  # a yo-yo passes water of several depths: dots coloured by depth
            dots = ax.scatter(t_s / 3600.0, values, c=depth_m, s=3, cmap="viridis_r", vmin=0.0,
                              vmax=depth_max, linewidths=0)
        else:
            ax.plot(t_s / 3600.0, values, color=vehicle_colour(run.vehicles, vehicle),
                    linewidth=1.0)
        ax.set_title(f"{vehicle}: along its track", fontsize="small", loc="left")
        ax.set_ylabel(f"salinity{unit}")
        ax.grid(True, alpha=0.3)
        right.append(ax)
        if k == len(vehicles) - 1:
            ax.set_xlabel("mission time [h]")
    if dots is not None:
        bar = fig.colorbar(dots, ax=right, shrink=0.9)
        bar.set_label("sample depth [m]")
        bar.ax.invert_yaxis()
    fig.suptitle(f"{title_prefix(run)}: salinity of the water sampled (from the ocean data "
                 "file; the vehicles map temperature)", fontsize="medium")
    return fig
