"""Views of a volume run in depth: vertical sections along each vehicle's track and the profiles
the vehicles sampled.

A section is the distance along the track against depth: the map (the combined model's final
estimate, and the truth beside it when the run has one) taken at the cell under each point of
the track and interpolated linearly between the layers, with the vehicle's samples at their
depths on top, coloured alike. Sections and profiles share the run's temperature scale.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.image import AxesImage

from auvsampler.analysis.map_layout import add_colorbar
from auvsampler.analysis.plot_data import (
    NothingToPlotError,
    final_predictions,
    has_truth,
    is_volume,
    no_samples,
    positions,
    temperature_scale,
    title_prefix,
    truth_label,
)
from auvsampler.analysis.style import DEGREE_C, format_hours, temperature_cmap, vehicle_colour
from auvsampler.grid import MissionGrid
from auvsampler.mission import layer_mae_c
from auvsampler.runs import COMBINED_MODEL, RunFolder, Table

SECTION_COLUMNS = 600
"""Points along the track a section is drawn at (at most)."""
SECTION_ROWS = 120
"""Depths between the shallowest and deepest layer a section is drawn at."""
MAX_PROFILE_POINTS = 20_000
"""Samples drawn per vehicle (every n-th beyond)."""
PROFILE_WINDOW_S = 3600.0
"""The stretch of mission time a depth-against-time panel shows (its start)."""
SECTION_LENGTH_M = 15_000.0
"""The longest stretch of track one section panel shows (a longer track takes more rows)."""
SECTION_SAMPLES = 400
"""Samples drawn on one section panel (every n-th beyond): dots, not a carpet."""


def track_distance_m(east_m: np.ndarray, north_m: np.ndarray) -> np.ndarray:
    """The distance along a track from its first point to each point (m)."""
    steps = np.hypot(np.diff(east_m), np.diff(north_m))
    return np.concatenate([[0.0], np.cumsum(steps)])


def section_c(grid: MissionGrid, volume_c: np.ndarray, east_m: np.ndarray, north_m: np.ndarray,
              depths_m: np.ndarray) -> np.ndarray:
    """A volume ``(n_layers, nx, ny)`` under the points ``(east_m, north_m)`` at ``depths_m``:
    ``(len(depths_m), len(east_m))``, the cell's value under each point, linear between layers
    (NaN off the grid, on land and between a layer and a deeper one that is land)."""
    ix, iy = grid.cell_of_east_north(east_m, north_m)
    inside = (ix >= 0) & (ix < grid.nx) & (iy >= 0) & (iy < grid.ny)
    columns = np.full((grid.n_layers, len(ix)), np.nan)
    columns[:, inside] = volume_c[:, ix[inside], iy[inside]]
    layers = np.asarray(grid.depths_m, float)
    if len(layers) == 1:
        return np.repeat(columns, len(depths_m), axis=0)
    deeper = np.clip(np.searchsorted(layers, depths_m, side="right"), 1, len(layers) - 1)
    above = deeper - 1
    w = np.clip((depths_m - layers[above]) / (layers[deeper] - layers[above]), 0.0, 1.0)[:, None]
    mixed = (1.0 - w) * columns[above] + w * columns[deeper]
    return np.where(w <= 0.0, columns[above], np.where(w >= 1.0, columns[deeper], mixed))


def _vehicle_samples(run: RunFolder, vehicle: str) -> Table:
    """A vehicle's samples in time order."""
    return run.samples.select("vehicle", vehicle)


def _every(n: int, most: int) -> int:
    return max(1, -(-n // most))


def _draw_section(ax: Axes, run: RunFolder, volume_c: np.ndarray, vehicle: str,
                  norm: Normalize, title: str, window_m: tuple[float, float] | None = None
                  ) -> AxesImage:
    """One section of ``volume_c`` along the vehicle's track (the stretch ``window_m`` of
    distance along it, default the whole track), its samples on top."""
    t, e, n = positions(run, vehicle)
    dist = track_distance_m(e, n)
    start_m, end_m = window_m if window_m is not None else (0.0, float(dist[-1]))
    along = np.linspace(start_m, end_m, SECTION_COLUMNS)
    depths = np.asarray(run.grid.depths_m, float)
    rows = np.linspace(depths[0], depths[-1], SECTION_ROWS)
    values = section_c(run.grid, volume_c, np.interp(along, dist, e), np.interp(along, dist, n),
                       rows)
    image = ax.imshow(np.ma.masked_invalid(values), origin="upper", aspect="auto",
                      extent=(start_m / 1000.0, end_m / 1000.0, rows[-1], rows[0]),
                      cmap=temperature_cmap().with_extremes(bad="#b4b0a8"), norm=norm,
                      interpolation="nearest")
    samples = _vehicle_samples(run, vehicle)
    s_dist = np.interp(samples["time_s"], t, dist) if len(samples) else np.empty(0)
    inside = (s_dist >= start_m) & (s_dist <= end_m)
    if inside.any():
        picked = np.flatnonzero(inside)[::_every(int(inside.sum()), SECTION_SAMPLES)]
        ax.scatter(s_dist[picked] / 1000.0, samples["depth_m"][picked],
                   c=samples["value_c"][picked], cmap=temperature_cmap(), norm=norm, s=9,
                   edgecolors="white", linewidths=0.4, zorder=3)
    ax.set_yticks(depths, [f"{d:g}" for d in depths])
    ax.set_ylim(max(rows[-1], float(np.nanmax(samples["depth_m"], initial=rows[-1]))),
                min(rows[0], float(np.nanmin(samples["depth_m"], initial=rows[0]))))
    ax.set_xlim(start_m / 1000.0, max(end_m / 1000.0, start_m / 1000.0 + 1e-3))
    ax.set_title(title, fontsize="medium", color=vehicle_colour(run.vehicles, vehicle))
    return image


def section_windows(length_m: float, most_m: float = SECTION_LENGTH_M) -> list[tuple[float,
                                                                                     float]]:
    """A track of ``length_m`` cut into equal stretches of at most ``most_m``."""
    n = max(1, math.ceil(length_m / most_m))
    edges = np.linspace(0.0, length_m, n + 1)
    return [(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def fig_sections(run: RunFolder, norm: Normalize | None = None) -> Figure:
    """For every vehicle, the section along its track of the combined model's final estimate
    (and of the truth), with its samples at their depths; a track longer than
    :data:`SECTION_LENGTH_M` is cut into stretches, one row each."""
    if not is_volume(run):
        raise NothingToPlotError("the run maps one depth layer (no volume to cut)")
    preds = final_predictions(run)
    if not preds:
        raise NothingToPlotError("snapshots.npz holds no GP snapshot")
    lengths = {v: float(track_distance_m(*positions(run, v)[1:])[-1]) for v in run.vehicles}
    vehicles = [v for v in run.vehicles if lengths[v] > 0.0]
    if not vehicles:
        raise NothingToPlotError("no vehicle moved (tracks.csv and samples.csv hold no track)")
    model = COMBINED_MODEL if COMBINED_MODEL in preds else next(iter(preds))
    t_s, mean, _ = preds[model]
    norm = norm or temperature_scale(run)
    panels = [("estimate", mean)] + ([("truth", run.truth_c)] if has_truth(run) else [])
    stretches = [(v, w, len(section_windows(lengths[v])))
                 for v in vehicles for w in section_windows(lengths[v])]
    fig = Figure(figsize=(6.2 * len(panels) + 1.0, 2.4 * len(stretches) + 0.9),
                 layout="constrained")
    axes = fig.subplots(len(stretches), len(panels), squeeze=False, sharey="row")
    image = None
    for row, (vehicle, window, n_windows) in zip(axes, stretches, strict=True):
        part = "" if n_windows == 1 else (f", {window[0] / 1000:.0f}-{window[1] / 1000:.0f} km "
                                          f"of {lengths[vehicle] / 1000:.0f}")
        for ax, (what, volume) in zip(row, panels, strict=True):
            image = _draw_section(ax, run, volume, vehicle, norm, f"{vehicle}: {what}{part}",
                                  window)
        row[0].set_ylabel("depth [m]")
    for ax in axes[-1]:
        ax.set_xlabel("distance along the track [km]")
    add_colorbar(fig, image, list(axes.ravel()), f"temperature [{DEGREE_C}]")
    what = "combined map" if model == COMBINED_MODEL else f"onboard {model}"
    against = f" and the {truth_label(run)}" if has_truth(run) else ""
    fig.suptitle(f"{title_prefix(run)}: sections along the tracks, {what} at "
                 f"{format_hours(t_s)}{against}; dots: samples", fontsize="medium")
    return fig


def _layer_means(volume_c: np.ndarray, land: np.ndarray) -> np.ndarray:
    """The mean over each layer's sea cells (NaN where a layer has none finite)."""
    out = np.full(volume_c.shape[0], np.nan)
    for k in range(volume_c.shape[0]):
        sea = volume_c[k][~land[k] & np.isfinite(volume_c[k])]
        if sea.size:
            out[k] = sea.mean()
    return out


def fig_profiles(run: RunFolder) -> Figure:
    """The depths each vehicle sampled against mission time (one panel each; over the first
    :data:`PROFILE_WINDOW_S` of a longer mission, where the yo-yos are still apart), every
    sample's temperature against its depth with the truth's mean per layer, and the MAE per
    layer of the prior and of the final estimate (how much the map gained at each depth)."""
    if not is_volume(run):
        raise NothingToPlotError("the run maps one depth layer (no profiles to draw)")
    vehicles = [v for v in run.vehicles if len(run.samples.select("vehicle", v))]
    if not vehicles:
        raise no_samples(run)
    depths = np.asarray(run.grid.depths_m, float)
    fig = Figure(figsize=(13.0, max(4.6, 2.2 * len(vehicles) + 1.0)), layout="constrained")
    spec = fig.add_gridspec(len(vehicles), 3, width_ratios=(1.8, 1.0, 0.8))
    first = fig.add_subplot(spec[0, 0])
    time_axes = [first] + [fig.add_subplot(spec[k, 0], sharex=first, sharey=first)
                           for k in range(1, len(vehicles))]
    ax_t = fig.add_subplot(spec[:, 1])
    ax_e = fig.add_subplot(spec[:, 2], sharey=ax_t)
    end_s = float(np.nanmax(run.samples["time_s"]))
    window_s = min(end_s, PROFILE_WINDOW_S)
    for ax, vehicle in zip(time_axes, vehicles, strict=True):
        rows = _vehicle_samples(run, vehicle)
        colour = vehicle_colour(run.vehicles, vehicle)
        early = rows["time_s"] <= rows["time_s"][0] + window_s
        ax.plot(rows["time_s"][early] / 3600.0, rows["depth_m"][early], color=colour,
                linewidth=0.9)
        step = _every(len(rows), MAX_PROFILE_POINTS)
        ax_t.scatter(rows["value_c"][::step], rows["depth_m"][::step], color=colour, s=4,
                     alpha=0.35, linewidths=0, label=vehicle)
        for d in depths:
            ax.axhline(d, color="0.6", linestyle=":", linewidth=0.8)
        ax.set_ylabel("depth [m]")
        shown = "" if window_s >= end_s else (f"; depth over the first {window_s / 3600:g} h "
                                              f"of {end_s / 3600:.3g}")
        ax.set_title(f"{vehicle}: {len(rows):,} samples{shown}", fontsize="medium",
                     color=colour)
        ax.grid(True, axis="x", alpha=0.3)
    first.set_yticks(depths, [f"{d:g}" for d in depths])
    first.invert_yaxis()
    time_axes[-1].set_xlabel("mission time [h]")
    land = run.grid.layer_land
    truth = has_truth(run)
    if truth:
        ax_t.plot(_layer_means(run.truth_c, land), depths, color="black", marker="o",
                  markersize=3.5, linewidth=1.4, label="truth, layer mean")
    ax_t.set_yticks(depths, [f"{d:g}" for d in depths])
    ax_t.set_ylim(time_axes[0].get_ylim())
    ax_t.set_xlabel(f"temperature [{DEGREE_C}]")
    ax_t.set_ylabel("depth [m]")
    ax_t.grid(True, alpha=0.3)
    ax_t.legend(fontsize="small", markerscale=2.0)
    ax_t.set_title("temperature against depth", fontsize="medium")
    preds = final_predictions(run)
    if truth and preds:
        model = COMBINED_MODEL if COMBINED_MODEL in preds else next(iter(preds))
        for label, volume, colour, style in (
                ("prior", run.prior_c, "0.45", "--"),
                (f"final estimate ({model})", preds[model][1], "#d62728", "-")):
            ax_e.plot(layer_mae_c(run.truth_c, volume, land), depths, color=colour,
                      linestyle=style, marker="o", markersize=3.5, linewidth=1.4, label=label)
        ax_e.legend(fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.14),
                    frameon=False)  # under the panel: over no point
        ax_e.set_xlim(left=0.0)
    else:
        ax_e.text(0.5, 0.5, "no truth: no error to show", ha="center", va="center",
                  transform=ax_e.transAxes, fontsize="small", color="0.4")
    ax_e.set_xlabel(f"MAE against the truth [{DEGREE_C}]")
    ax_e.set_title("error per layer", fontsize="medium")
    ax_e.grid(True, alpha=0.3)
    ax_e.tick_params(labelleft=False)
    fig.suptitle(f"{title_prefix(run)}: the depths sampled and the profiles measured",
                 fontsize="medium")
    return fig
