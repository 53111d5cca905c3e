"""Maps of where the vehicles went: their tracks with the cells they sampled, and every raw
sample coloured by the measured temperature; each map shows the cells and samples of one depth
layer of the grid (``layer``, default 0: the only one of a one-layer mission)."""

from __future__ import annotations

import numpy as np
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from auvsampler.analysis.map_layout import add_colorbar
from auvsampler.analysis.plot_data import (
    NothingToPlotError,
    has_truth,
    layer_grid,
    layer_map,
    layer_note,
    layer_rows,
    no_samples,
    positions,
    temperature_scale,
    title_prefix,
    truth_label,
)
from auvsampler.analysis.style import (
    DEGREE_C,
    cell_outlines,
    draw_map,
    format_hours,
    temperature_cmap,
    vehicle_colour,
)
from auvsampler.runs import RunFolder

MAX_SCATTER_POINTS = 60_000
TRACK_OUTLINE = [patheffects.Stroke(linewidth=2.2, foreground="white", alpha=0.8),
                 patheffects.Normal()]


def draw_tracks(ax: Axes, run: RunFolder, until_s: float | None = None) -> list[Line2D]:
    """Every vehicle's track (up to ``until_s``) in its colour, start and end marked; one line
    per vehicle for the legend."""
    lines = []
    vehicles = run.vehicles
    for v in vehicles:
        t, e, n = positions(run, v)
        if until_s is not None:
            keep = t <= until_s
            e, n = e[keep], n[keep]
        if e.size == 0:
            continue
        colour = vehicle_colour(vehicles, v)
        (line,) = ax.plot(e / 1000.0, n / 1000.0, color=colour, linewidth=1.1, zorder=4,
                          path_effects=TRACK_OUTLINE, label=v)
        ax.plot(e[0] / 1000.0, n[0] / 1000.0, "o", color=colour, markeredgecolor="white",
                markersize=7, zorder=5)
        ax.plot(e[-1] / 1000.0, n[-1] / 1000.0, "^", color=colour, markeredgecolor="white",
                markersize=8, zorder=5)
        lines.append(line)
    return lines


def _cells_note(cells, vehicles: list[str]) -> str:
    """``N cells sampled`` by the vehicles drawn (the ones outlined), and the cells an actor's
    run holds from its peers, whose tracks it does not have."""
    own = np.isin(cells["vehicle"], vehicles)
    drawn = {(int(a), int(b)) for a, b in zip(cells["ix"][own], cells["iy"][own], strict=True)}
    others = {(int(a), int(b)) for a, b in zip(cells["ix"][~own], cells["iy"][~own],
                                                strict=True)}
    note = f"{len(drawn)} cells sampled"
    return note + (f", {len(others)} received from peers" if others else "")


def fig_tracks(run: RunFolder, norm: Normalize | None = None, layer: int = 0) -> Figure:
    """Every vehicle's track over the truth (or prior), with the cells it sampled in ``layer``
    outlined."""
    norm = norm or temperature_scale(run)
    vehicles = run.vehicles
    if not vehicles:
        raise NothingToPlotError("no vehicle positions (tracks.csv and samples.csv are empty)")
    background, what = (run.truth_c, truth_label(run)) if has_truth(run) else (
        run.prior_c, "prior")
    fig = Figure(figsize=(7.6, 6.2), layout="constrained")
    ax = fig.subplots()
    image = draw_map(ax, layer_grid(run, layer), layer_map(run, background, layer),
                     cmap=temperature_cmap(), norm=norm)
    handles: list = []
    n_veh = max(1, len(vehicles))
    layer_cells = layer_rows(run, run.cells, layer)
    for k, v in enumerate(vehicles):
        cells = layer_cells.select("vehicle", v)
        if len(cells):
            uniq = np.unique(np.column_stack([cells["ix"], cells["iy"]]), axis=0)
            inset = 0.04 + 0.32 * k / n_veh
            outlines = cell_outlines(run.grid, uniq[:, 0], uniq[:, 1],
                                     colour=vehicle_colour(vehicles, v), inset=inset)
            outlines.set_zorder(4.5)  # above the tracks (4), below the start/end markers (5)
            outlines.set_linewidth(0.6)  # thin and see-through: the field shows inside
            outlines.set_alpha(0.75)
            ax.add_collection(outlines)
    lines = draw_tracks(ax, run)
    handles.extend(lines)
    handles.append(Line2D([], [], marker="o", linestyle="", color="0.3", label="start"))
    handles.append(Line2D([], [], marker="^", linestyle="", color="0.3", label="end"))
    handles.append(Line2D([], [], marker="s", linestyle="", markerfacecolor="none",
                          markeredgecolor="0.3", label="sampled cell"))
    add_colorbar(fig, image, ax, f"temperature [{DEGREE_C}]")
    fig.legend(handles=handles, loc="outside lower center", ncol=min(6, len(handles)),
               fontsize="small", frameon=False)
    ax.set_title(f"{title_prefix(run)}: tracks over the {what.split(' (')[0]}, "
                 f"{format_hours(run.duration_s)}, {_cells_note(layer_cells, vehicles)}"
                 f"{layer_note(run, layer)}", fontsize="medium")
    return fig


def fig_samples(run: RunFolder, norm: Normalize | None = None, layer: int = 0) -> Figure:
    """Every raw sample of ``layer`` at its position, coloured by the measured temperature, over
    a thin line per vehicle in its colour, with its start and end marked."""
    samples = layer_rows(run, run.samples, layer)
    if len(samples) == 0:
        if not len(run.samples):
            raise no_samples(run)
        raise NothingToPlotError(f"samples.csv holds no samples in layer {layer}")
    norm = norm or temperature_scale(run)
    fig = Figure(figsize=(7.6, 6.2), layout="constrained")
    ax = fig.subplots()
    draw_map(ax, layer_grid(run, layer), None, cmap=temperature_cmap(), norm=norm)
    ax.set_facecolor("#e8eef2")
    step = max(1, -(-len(samples) // MAX_SCATTER_POINTS))
    vehicles = sorted(set(samples["vehicle"].tolist()), key=lambda v: (
        run.vehicles.index(v) if v in run.vehicles else len(run.vehicles), v))
    handles: list = []
    sc = None
    for v in vehicles:
        rows = np.flatnonzero(samples["vehicle"] == v)
        rows = rows[np.argsort(samples["time_s"][rows], kind="stable")]
        east, north = samples["east_m"][rows] / 1000.0, samples["north_m"][rows] / 1000.0
        colour = vehicle_colour(run.vehicles, v)
        (line,) = ax.plot(east, north, color=colour, linewidth=4.5, alpha=0.6, zorder=2.5,
                          solid_capstyle="round", label=v)
        shown = rows[::step]
        sc = ax.scatter(samples["east_m"][shown] / 1000.0, samples["north_m"][shown] / 1000.0,
                        c=samples["value_c"][shown], cmap=temperature_cmap(), norm=norm, s=6,
                        linewidths=0, zorder=3)
        ax.plot(east[0], north[0], "o", color=colour, markeredgecolor="white", markersize=8,
                zorder=5)
        ax.plot(east[-1], north[-1], "^", color=colour, markeredgecolor="white", markersize=9,
                zorder=5)
        handles.append(line)
    handles.append(Line2D([], [], marker="o", linestyle="", color="0.3", label="start"))
    handles.append(Line2D([], [], marker="^", linestyle="", color="0.3", label="end"))
    add_colorbar(fig, sc, ax, f"measured temperature [{DEGREE_C}]")
    fig.legend(handles=handles, loc="outside lower center", ncol=min(6, len(handles)),
               fontsize="small", frameon=False)
    note = f", 1 in {step} drawn" if step > 1 else ""
    ax.set_title(f"{title_prefix(run)}: measured temperature{layer_note(run, layer)}, "
                 f"{len(samples)} samples from "
                 f"{len(vehicles)} vehicle{'s' if len(vehicles) != 1 else ''}{note}",
                 fontsize="medium")
    return fig
