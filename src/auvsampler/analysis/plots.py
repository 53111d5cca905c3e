"""Post-mission figures of a run folder (matplotlib, no pyplot, no screen).

Each ``fig_*`` function takes a :class:`RunFolder` and returns a ``matplotlib.figure.Figure``, or
raises :class:`NothingToPlotError` when the run lacks the data (e.g. a real mission has no truth).
All temperature maps of a run share one colour scale, as in the seed's figures.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from auvsampler.analysis.style import (
    DEGREE_C,
    cell_outlines,
    diverging_cmap,
    draw_map,
    format_hours,
    format_latlon,
    latlon_axes,
    model_colour,
    spread_cmap,
    temperature_cmap,
    temperature_norm,
    vehicle_colour,
)
from auvsampler.mission.metrics import mae_c
from auvsampler.runs.layout import COMBINED_MODEL
from auvsampler.runs.reader import RunFolder, Table

MAX_SCATTER_POINTS = 60_000
TRACK_OUTLINE = [patheffects.Stroke(linewidth=3.2, foreground="white"), patheffects.Normal()]


class NothingToPlotError(Exception):
    """The run folder lacks what a figure needs (the message says what)."""


# --------------------------------------------------------------------------------------------
# data helpers
# --------------------------------------------------------------------------------------------
def has_truth(run: RunFolder) -> bool:
    return bool(np.isfinite(run.truth_c[~run.land]).any())


def final_predictions(run: RunFolder) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """The last snapshot of every model: {model: (time_s, mean_c, sd_c)}, combined first."""
    out = {}
    for model in run.snapshots.models:
        last = run.snapshots.last(model)
        if last is not None:
            out[model] = last
    return out


def positions(run: RunFolder, vehicle: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time_s, east_m, north_m) of a vehicle in time order: its track fixes, else its samples."""
    table: Table = run.tracks.select("vehicle", vehicle)
    if len(table) == 0:
        table = run.samples.select("vehicle", vehicle)
    return table["time_s"], table["east_m"], table["north_m"]


def temperature_scale(run: RunFolder) -> Normalize:
    """The shared colour scale: prior, truth, every snapshot mean and the bulk of the samples."""
    fields: list[np.ndarray | None] = [run.prior_c, run.truth_c]
    fields.extend(run.snapshots.mean_c.values())
    values = run.samples["value_c"]
    values = values[np.isfinite(values)]
    if values.size:
        fields.append(np.percentile(values, [0.5, 99.5]))
    return temperature_norm(*fields)


def _title_prefix(run: RunFolder) -> str:
    return f"{run.scenario}"


def _truth_label(run: RunFolder) -> str:
    if run.truth_time_posix_s is None:
        return "true temperature"
    when = datetime.fromtimestamp(run.truth_time_posix_s, UTC).strftime("%Y-%m-%d %H:%M UTC")
    return f"true temperature ({when})"


def _columns(n_panels: int) -> int:
    """Panels per row: all in one row up to three, 2 x 2 for four, else rows of three."""
    return n_panels if n_panels <= 3 else (2 if n_panels == 4 else 3)


def _map_axes(fig: Figure, n: int) -> list[Axes]:
    cols = _columns(n)
    rows = -(-n // cols)
    flat = list(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return flat[:n]


def _map_figure(run: RunFolder, n_panels: int, panel_width_in: float = 4.0) -> Figure:
    """A figure sized so that ``n_panels`` equal-aspect maps fill it (no wasted gaps)."""
    cols = _columns(n_panels)
    rows = -(-n_panels // cols)
    aspect = run.grid.ny / run.grid.nx
    panel_height_in = min(panel_width_in * aspect, 6.0)
    width = cols * (panel_height_in / aspect + 0.45) + 1.25
    height = rows * (panel_height_in + 1.3) + 0.45
    return Figure(figsize=(width, height), layout="constrained")


def _label_axes(axes: list[Axes], cols: int) -> None:
    """Axis labels on the outer panels only; latitude ticks on the last column only."""
    n = len(axes)
    for k, ax in enumerate(axes):
        ax.set_xlabel("km east of grid centre" if k >= n - cols else "")
        ax.set_ylabel("km north of grid centre" if k % cols == 0 else "")
        geo = latlon_axes(ax)
        last_column = k % cols == cols - 1 or k == n - 1
        if "latitude axis" in geo and not last_column:
            geo["latitude axis"].set_visible(False)
        if "longitude axis" in geo and k >= cols:
            geo["longitude axis"].set_xlabel("")


def _colorbar(fig: Figure, mappable: object, axes: Axes | list[Axes], label: str) -> None:
    fig.colorbar(mappable, ax=axes, label=label, shrink=0.9, pad=0.015)


def _model_title(panel: str, time_s: float) -> str:
    """Panel title of a model name, possibly "name (= twin, ...)" from _predictions_or_raise."""
    model, _, twins = panel.partition(" (= ")
    title = "all vehicles (combined)" if model == COMBINED_MODEL else f"onboard {model}"
    title += f", {format_hours(time_s)}"
    if twins:
        title += f"\nidentical: onboard {twins.rstrip(')')}"
    return title


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------
def fig_fields(run: RunFolder, norm: Normalize | None = None) -> Figure:
    """The prior the vehicles start from and the true field they are evaluated against."""
    norm = norm or temperature_scale(run)
    panels = [("prior (model mean used by the GP)", run.prior_c)]
    if has_truth(run):
        panels.append((_truth_label(run), run.truth_c))
    fig = _map_figure(run, len(panels))
    axes = _map_axes(fig, len(panels))
    image = None
    for ax, (title, values) in zip(axes, panels, strict=True):
        image = draw_map(ax, run.grid, values, cmap=temperature_cmap(), norm=norm, title=title)
    _label_axes(axes, _columns(len(axes)))
    _colorbar(fig, image, axes, f"temperature [{DEGREE_C}]")
    g = run.grid
    fig.suptitle(
        f"{_title_prefix(run)}: mission area, {g.nx} x {g.ny} cells of {g.cell_size_m:.0f} m "
        f"centred on {format_latlon(g.centre_lat_deg, g.centre_lon_deg)}",
        fontsize="medium",
    )
    return fig


def _draw_tracks(ax: Axes, run: RunFolder, until_s: float | None = None) -> list[Line2D]:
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
        (line,) = ax.plot(e / 1000.0, n / 1000.0, color=colour, linewidth=1.5, zorder=4,
                          path_effects=TRACK_OUTLINE, label=v)
        ax.plot(e[0] / 1000.0, n[0] / 1000.0, "o", color=colour, markeredgecolor="white",
                markersize=7, zorder=5)
        ax.plot(e[-1] / 1000.0, n[-1] / 1000.0, "^", color=colour, markeredgecolor="white",
                markersize=8, zorder=5)
        lines.append(line)
    return lines


def fig_tracks(run: RunFolder, norm: Normalize | None = None) -> Figure:
    """Every vehicle's track over the truth (or prior), with the cells it sampled outlined."""
    norm = norm or temperature_scale(run)
    vehicles = run.vehicles
    if not vehicles:
        raise NothingToPlotError("no vehicle positions (tracks.csv and samples.csv are empty)")
    background, what = (run.truth_c, _truth_label(run)) if has_truth(run) else (
        run.prior_c, "prior")
    fig = Figure(figsize=(7.6, 6.2), layout="constrained")
    ax = fig.subplots()
    image = draw_map(ax, run.grid, background, cmap=temperature_cmap(), norm=norm)
    handles: list = []
    n_veh = max(1, len(vehicles))
    for k, v in enumerate(vehicles):
        cells = run.cells.select("vehicle", v)
        if len(cells):
            uniq = np.unique(np.column_stack([cells["ix"], cells["iy"]]), axis=0)
            inset = 0.04 + 0.32 * k / n_veh
            outlines = cell_outlines(run.grid, uniq[:, 0], uniq[:, 1],
                                     colour=vehicle_colour(vehicles, v), inset=inset)
            outlines.set_zorder(4.5)  # above the tracks (4), below the start/end markers (5)
            outlines.set_linewidth(1.1)
            ax.add_collection(outlines)
    lines = _draw_tracks(ax, run)
    handles.extend(lines)
    handles.append(Line2D([], [], marker="o", linestyle="", color="0.3", label="start"))
    handles.append(Line2D([], [], marker="^", linestyle="", color="0.3", label="end"))
    handles.append(Line2D([], [], marker="s", linestyle="", markerfacecolor="none",
                          markeredgecolor="0.3", label="sampled cell"))
    _colorbar(fig, image, ax, f"temperature [{DEGREE_C}]")
    fig.legend(handles=handles, loc="outside lower center", ncol=min(6, len(handles)),
               fontsize="small", frameon=False)
    n_cells = len({(int(a), int(b)) for a, b in zip(run.cells["ix"], run.cells["iy"],
                                                      strict=True)})
    ax.set_title(f"{_title_prefix(run)}: tracks over the {what.split(' (')[0]}, "
                 f"{format_hours(run.duration_s)}, {n_cells} cells sampled", fontsize="medium")
    return fig


def fig_samples(run: RunFolder, norm: Normalize | None = None) -> Figure:
    """Every raw sample at its position, coloured by the measured temperature, over a thin line
    per vehicle in its colour, with its start and end marked."""
    samples = run.samples
    if len(samples) == 0:
        raise NothingToPlotError("samples.csv holds no samples")
    norm = norm or temperature_scale(run)
    fig = Figure(figsize=(7.6, 6.2), layout="constrained")
    ax = fig.subplots()
    draw_map(ax, run.grid, None, cmap=temperature_cmap(), norm=norm)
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
    _colorbar(fig, sc, ax, f"measured temperature [{DEGREE_C}]")
    fig.legend(handles=handles, loc="outside lower center", ncol=min(6, len(handles)),
               fontsize="small", frameon=False)
    note = f", 1 in {step} drawn" if step > 1 else ""
    ax.set_title(f"{_title_prefix(run)}: measured temperature, {len(samples)} samples from "
                 f"{len(vehicles)} vehicle{'s' if len(vehicles) != 1 else ''}{note}",
                 fontsize="medium")
    return fig


def _same(a: tuple[float, np.ndarray, np.ndarray], b: tuple[float, np.ndarray, np.ndarray]) -> bool:
    return a[0] == b[0] and all(np.allclose(x, y, rtol=0.0, atol=1e-6, equal_nan=True)
                                for x, y in zip(a[1:], b[1:], strict=True))


def _predictions_or_raise(run: RunFolder) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """Final predictions to draw, one panel each; onboard models identical to an earlier panel
    (e.g. with perfect communication) are folded into it and named in its title."""
    preds = final_predictions(run)
    if not preds:
        raise NothingToPlotError("snapshots.npz holds no GP snapshot")
    shown: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
    twins: dict[str, list[str]] = {}
    for model, pred in preds.items():
        match = next((m for m, p in shown.items() if _same(p, pred)), None)
        if match is None:
            shown[model] = pred
            twins[model] = []
        else:
            twins[match].append(model)
    return {_panel_name(m, twins[m]): p for m, p in shown.items()}


def _panel_name(model: str, twins: list[str]) -> str:
    if not twins:
        return model
    return f"{model} (= {', '.join(twins)})"


def fig_prediction(run: RunFolder, norm: Normalize | None = None) -> Figure:
    """The final GP mean of the combined model and of every vehicle's onboard model."""
    preds = _predictions_or_raise(run)
    norm = norm or temperature_scale(run)
    fig = _map_figure(run, len(preds))
    axes = _map_axes(fig, len(preds))
    image = None
    for ax, (model, (t_s, mean, _)) in zip(axes, preds.items(), strict=True):
        title = _model_title(model, t_s)
        if has_truth(run):
            title += f"\nMAE {mae_c(run.truth_c, mean, run.land):.4f} {DEGREE_C}"
        image = draw_map(ax, run.grid, mean, cmap=temperature_cmap(), norm=norm, title=title)
    _label_axes(axes, _columns(len(axes)))
    _colorbar(fig, image, axes, f"predicted temperature [{DEGREE_C}]")
    fig.suptitle(f"{_title_prefix(run)}: GP prediction (posterior mean)", fontsize="medium")
    return fig


def fig_sd(run: RunFolder) -> Figure:
    """The final GP posterior standard deviation of every model, on one scale."""
    preds = _predictions_or_raise(run)
    sds = [sd for _, _, sd in preds.values()]
    top = max(float(np.nanmax(sd)) if np.isfinite(sd).any() else 0.0 for sd in sds)
    norm = Normalize(0.0, top if top > 0 else 1.0)
    fig = _map_figure(run, len(preds))
    axes = _map_axes(fig, len(preds))
    image = None
    for ax, (model, (t_s, _, sd)) in zip(axes, preds.items(), strict=True):
        title = f"{_model_title(model, t_s)}\nmean sd {np.nanmean(sd):.4f} {DEGREE_C}"
        image = draw_map(ax, run.grid, sd, cmap=spread_cmap(), norm=norm, title=title)
        _draw_tracks(ax, run, until_s=t_s)
    _label_axes(axes, _columns(len(axes)))
    _colorbar(fig, image, axes, f"posterior standard deviation [{DEGREE_C}]")
    fig.suptitle(f"{_title_prefix(run)}: GP uncertainty, with the tracks so far",
                 fontsize="medium")
    return fig


def fig_error(run: RunFolder) -> Figure:
    """Prediction minus truth for every model (red: too warm, blue: too cold)."""
    preds = _predictions_or_raise(run)
    if not has_truth(run):
        raise NothingToPlotError("fields.npz holds no true field to compare with")
    errors = {m: mean - run.truth_c for m, (_, mean, _) in preds.items()}
    top = max(float(np.nanmax(np.abs(e))) if np.isfinite(e).any() else 0.0
              for e in errors.values())
    norm = Normalize(-top if top > 0 else -1.0, top if top > 0 else 1.0)
    fig = _map_figure(run, len(preds))
    axes = _map_axes(fig, len(preds))
    image = None
    for ax, (model, err) in zip(axes, errors.items(), strict=True):
        t_s = preds[model][0]
        title = (f"{_model_title(model, t_s)}\n"
                 f"MAE {np.nanmean(np.abs(err[~run.land])):.4f} {DEGREE_C}")
        image = draw_map(ax, run.grid, err, cmap=diverging_cmap(), norm=norm, title=title)
    _label_axes(axes, _columns(len(axes)))
    _colorbar(fig, image, axes, f"prediction - truth [{DEGREE_C}]")
    fig.suptitle(f"{_title_prefix(run)}: prediction error", fontsize="medium")
    return fig


def _same_metrics(a: Table, b: Table) -> bool:
    if len(a) != len(b) or len(a) == 0:
        return False
    return all(np.allclose(a[c], b[c], rtol=0.0, atol=1e-9, equal_nan=True)
               for c in ("time_s", "mae_c", "rmse_c", "mean_sd_c"))


def fig_metrics(run: RunFolder) -> Figure:
    """MAE, RMSE and mean posterior sd against mission time, one line per model."""
    if len(run.metrics) == 0:
        raise NothingToPlotError("metrics.csv holds no rows")
    vehicles = run.vehicles
    fig = Figure(figsize=(8.0, 7.4), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    panels = (("mae_c", "MAE"), ("rmse_c", "RMSE"), ("mean_sd_c", "mean posterior sd"))
    prior_mae = prior_rmse = None
    if has_truth(run) and np.isfinite(run.prior_c[~run.land]).any():
        prior_err = (run.prior_c - run.truth_c)[~run.land]
        prior_err = prior_err[np.isfinite(prior_err)]
        prior_mae = float(np.mean(np.abs(prior_err)))
        prior_rmse = float(np.sqrt(np.mean(prior_err**2)))
    combined = run.metrics_for(COMBINED_MODEL)
    for ax, (col, label) in zip(axes, panels, strict=True):
        for model in run.models:
            rows = run.metrics_for(model)
            if len(rows) == 0:
                continue
            is_combined = model == COMBINED_MODEL
            name = "combined (all vehicles)" if is_combined else f"onboard {model}"
            if not is_combined and _same_metrics(rows, combined):
                name += " (= combined)"
            ax.plot(rows["time_s"] / 3600.0, rows[col], color=model_colour(vehicles, model),
                    linewidth=2.2 if is_combined else 1.3, linestyle="-" if is_combined else "--",
                    label=name)
        ref = {"mae_c": prior_mae, "rmse_c": prior_rmse}.get(col)
        if ref is not None:
            ax.axhline(ref, color="0.5", linestyle=":", linewidth=1.2, label="prior")
        ax.set_ylabel(f"{label} [{DEGREE_C}]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("mission time [h]")
    axes[0].legend(fontsize="small", ncol=2)
    fig.suptitle(f"{_title_prefix(run)}: error and uncertainty over the mission",
                 fontsize="medium")
    return fig


FIGURES: dict[str, Callable[..., Figure]] = {
    "fields": fig_fields,
    "samples": fig_samples,
    "tracks": fig_tracks,
    "prediction": fig_prediction,
    "sd": fig_sd,
    "error": fig_error,
    "metrics": fig_metrics,
}
_SHARED_SCALE = {"fields", "samples", "tracks", "prediction"}


@dataclass
class FigureSet:
    """What :func:`save_figures` wrote, and why any figure was left out."""

    written: dict[str, Path] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)


def render_figures(run: RunFolder) -> dict[str, Figure | str]:
    """Every figure the run supports: {name: Figure} or {name: reason it was left out}."""
    norm = temperature_scale(run)
    out: dict[str, Figure | str] = {}
    for name, make in FIGURES.items():
        try:
            out[name] = make(run, norm) if name in _SHARED_SCALE else make(run)
        except NothingToPlotError as exc:
            out[name] = str(exc)
    return out


def figure_png(fig: Figure, dpi: int = 110) -> bytes:
    """A figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_figures(run: RunFolder, out_dir: str | Path, dpi: int = 130) -> FigureSet:
    """Write every supported figure as ``out_dir/<name>.png``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = FigureSet()
    for name, fig in render_figures(run).items():
        if isinstance(fig, str):
            result.skipped[name] = fig
            continue
        path = out / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        result.written[name] = path
    return result
