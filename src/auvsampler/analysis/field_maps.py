"""Maps of whole fields: the prior and the truth, and every model's final GP prediction,
uncertainty and error (onboard models identical to an earlier panel are folded into it); each
of one depth layer (``layer``, default 0: the only one of a one-layer mission)."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from auvsampler.analysis.map_layout import (
    add_colorbar,
    label_map_axes,
    map_axes,
    map_figure,
    panel_columns,
)
from auvsampler.analysis.plot_data import (
    NothingToPlotError,
    final_predictions,
    has_truth,
    layer_grid,
    layer_map,
    layer_note,
    temperature_scale,
    title_prefix,
    truth_label,
)
from auvsampler.analysis.style import (
    DEGREE_C,
    diverging_cmap,
    draw_map,
    format_hours,
    format_latlon,
    spread_cmap,
    temperature_cmap,
)
from auvsampler.analysis.track_maps import draw_tracks
from auvsampler.mission import mae_c
from auvsampler.runs import COMBINED_MODEL, RunFolder


def _model_title(panel: str, time_s: float) -> str:
    """Panel title of a model name, possibly "name (= twin, ...)" from _predictions_or_raise."""
    model, _, twins = panel.partition(" (= ")
    title = "all vehicles (combined)" if model == COMBINED_MODEL else f"onboard {model}"
    title += f", {format_hours(time_s)}"
    if twins:
        title += f"\nidentical: onboard {twins.rstrip(')')}"
    return title


def fig_fields(run: RunFolder, norm: Normalize | None = None, layer: int = 0) -> Figure:
    """The prior the vehicles start from and the true field they are evaluated against."""
    norm = norm or temperature_scale(run)
    panels = [("prior (model mean used by the GP)", layer_map(run, run.prior_c, layer))]
    if has_truth(run):
        panels.append((truth_label(run), layer_map(run, run.truth_c, layer)))
    fig = map_figure(run, len(panels))
    axes = map_axes(fig, len(panels))
    image = None
    grid = layer_grid(run, layer)
    for ax, (title, values) in zip(axes, panels, strict=True):
        image = draw_map(ax, grid, values, cmap=temperature_cmap(), norm=norm, title=title)
    label_map_axes(axes, panel_columns(len(axes)))
    add_colorbar(fig, image, axes, f"temperature [{DEGREE_C}]")
    g = run.grid
    fig.suptitle(
        f"{title_prefix(run)}: mission area, {g.nx} x {g.ny} cells of {g.cell_size_m:.0f} m "
        f"centred on {format_latlon(g.centre_lat_deg, g.centre_lon_deg)}{layer_note(run, layer)}",
        fontsize="medium",
    )
    return fig


def _same(a: tuple[float, np.ndarray, np.ndarray], b: tuple[float, np.ndarray, np.ndarray]) -> bool:
    return a[0] == b[0] and all(np.allclose(x, y, rtol=0.0, atol=1e-6, equal_nan=True)
                                for x, y in zip(a[1:], b[1:], strict=True))


def _predictions_or_raise(run: RunFolder, layer: int = 0
                          ) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """Final predictions of ``layer`` to draw, one panel each; onboard models identical to an
    earlier panel (e.g. with perfect communication) are folded into it and named in its title."""
    preds = {m: (t, layer_map(run, mean, layer), layer_map(run, sd, layer))
             for m, (t, mean, sd) in final_predictions(run).items()}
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


def fig_prediction(run: RunFolder, norm: Normalize | None = None, layer: int = 0) -> Figure:
    """The final GP mean of the combined model and of every vehicle's onboard model."""
    preds = _predictions_or_raise(run, layer)
    norm = norm or temperature_scale(run)
    fig = map_figure(run, len(preds))
    axes = map_axes(fig, len(preds))
    image = None
    grid = layer_grid(run, layer)
    truth = layer_map(run, run.truth_c, layer)
    for ax, (model, (t_s, mean, _)) in zip(axes, preds.items(), strict=True):
        title = _model_title(model, t_s)
        if has_truth(run):
            title += f"\nMAE {mae_c(truth, mean, grid.land):.4f} {DEGREE_C}"
        image = draw_map(ax, grid, mean, cmap=temperature_cmap(), norm=norm, title=title)
    label_map_axes(axes, panel_columns(len(axes)))
    add_colorbar(fig, image, axes, f"predicted temperature [{DEGREE_C}]")
    fig.suptitle(f"{title_prefix(run)}: GP prediction (posterior mean){layer_note(run, layer)}",
                 fontsize="medium")
    return fig


def fig_sd(run: RunFolder, layer: int = 0) -> Figure:
    """The final GP posterior standard deviation of every model, on one scale."""
    preds = _predictions_or_raise(run, layer)
    grid = layer_grid(run, layer)
    sds = [sd for _, _, sd in preds.values()]
    top = max(float(np.nanmax(sd)) if np.isfinite(sd).any() else 0.0 for sd in sds)
    norm = Normalize(0.0, top if top > 0 else 1.0)
    fig = map_figure(run, len(preds))
    axes = map_axes(fig, len(preds))
    image = None
    for ax, (model, (t_s, _, sd)) in zip(axes, preds.items(), strict=True):
        title = f"{_model_title(model, t_s)}\nmean sd {np.nanmean(sd):.4f} {DEGREE_C}"
        image = draw_map(ax, grid, sd, cmap=spread_cmap(), norm=norm, title=title)
        draw_tracks(ax, run, until_s=t_s)
    label_map_axes(axes, panel_columns(len(axes)))
    add_colorbar(fig, image, axes, f"posterior standard deviation [{DEGREE_C}]")
    fig.suptitle(f"{title_prefix(run)}: final GP uncertainty{layer_note(run, layer)}, with the "
                 "vehicles' tracks", fontsize="medium")
    return fig


def fig_error(run: RunFolder, layer: int = 0) -> Figure:
    """Prediction minus truth for every model (red: too warm, blue: too cold)."""
    preds = _predictions_or_raise(run, layer)
    if not has_truth(run):
        raise NothingToPlotError("fields.npz holds no true field to compare with")
    grid = layer_grid(run, layer)
    truth = layer_map(run, run.truth_c, layer)
    errors = {m: mean - truth for m, (_, mean, _) in preds.items()}
    top = max(float(np.nanmax(np.abs(e))) if np.isfinite(e).any() else 0.0
              for e in errors.values())
    norm = Normalize(-top if top > 0 else -1.0, top if top > 0 else 1.0)
    fig = map_figure(run, len(preds))
    axes = map_axes(fig, len(preds))
    image = None
    for ax, (model, err) in zip(axes, errors.items(), strict=True):
        t_s = preds[model][0]
        title = (f"{_model_title(model, t_s)}\n"
                 f"MAE {np.nanmean(np.abs(err[~grid.land])):.4f} {DEGREE_C}")
        image = draw_map(ax, grid, err, cmap=diverging_cmap(), norm=norm, title=title)
    label_map_axes(axes, panel_columns(len(axes)))
    add_colorbar(fig, image, axes, f"prediction - truth [{DEGREE_C}]")
    fig.suptitle(f"{title_prefix(run)}: prediction error{layer_note(run, layer)}",
                 fontsize="medium")
    return fig
