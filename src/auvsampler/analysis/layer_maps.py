"""Maps of a volume run layer by layer: for each depth layer the true field, the combined map's
final estimate and its error (estimate - truth, on one diverging scale for every layer; its
standard deviation when the run has no truth), one panel row per layer. The sd of a volume
flown in yo-yos is much the same at every depth, the error is not; the row's title gives the
layer's mean sd.

Each row has its own temperature scale (truth and estimate share it): the temperature changes
more from one layer to the next than across a layer, and one scale for all would flatten every
map. A figure holds at most :data:`LAYERS_PER_FIGURE` rows; deeper layers go to the next.
"""

from __future__ import annotations

import numpy as np
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from auvsampler.analysis.map_layout import label_map_axes
from auvsampler.analysis.plot_data import (
    NothingToPlotError,
    final_predictions,
    has_truth,
    is_volume,
    layer_grid,
    title_prefix,
)
from auvsampler.analysis.style import (
    DEGREE_C,
    diverging_cmap,
    draw_map,
    format_hours,
    spread_cmap,
    temperature_cmap,
    temperature_norm,
)
from auvsampler.mission import layer_mae_c
from auvsampler.runs import COMBINED_MODEL, RunFolder

LAYERS_PER_FIGURE = 6


def layer_groups(n_layers: int, per_figure: int = LAYERS_PER_FIGURE) -> list[range]:
    """The layers of each figure of :func:`fig_layers`, shallowest first."""
    return [range(a, min(a + per_figure, n_layers)) for a in range(0, n_layers, per_figure)]


def layer_figure_names(n_layers: int) -> list[str]:
    """The names of the layer figures of a run: "layers" when one holds them all, else
    "layers-A-B" for the layers A to B of each."""
    groups = layer_groups(n_layers)
    if len(groups) == 1:
        return ["layers"]
    return [f"layers-{g[0]}-{g[-1]}" for g in groups]


def _estimate(run: RunFolder) -> tuple[str, float, np.ndarray, np.ndarray]:
    """The combined model's final volume (else the first model's): (model, time_s, mean, sd)."""
    if not is_volume(run):
        raise NothingToPlotError("the run maps one depth layer (no volume to draw)")
    preds = final_predictions(run)
    if not preds:
        raise NothingToPlotError("snapshots.npz holds no GP snapshot")
    model = COMBINED_MODEL if COMBINED_MODEL in preds else next(iter(preds))
    return (model, *preds[model])


def fig_layers(run: RunFolder, layers: range | None = None) -> Figure:
    """One panel row per depth layer of ``layers`` (default: every layer): the truth, the final
    estimate with its MAE at that layer and its error (without a truth: the estimate and the
    posterior sd)."""
    model, t_s, mean, sd = _estimate(run)
    layers = range(run.grid.n_layers) if layers is None else layers
    run.grid.check_layers(list(layers))
    truth = has_truth(run)
    maes = layer_mae_c(run.truth_c, mean, run.grid.layer_land) if truth else None
    top_sd = float(np.nanmax(sd)) if np.isfinite(sd).any() else 0.0
    sd_norm = Normalize(0.0, top_sd if top_sd > 0 else 1.0)
    cols = 3 if truth else 2
    if truth:
        errors = mean[list(layers)] - run.truth_c[list(layers)]
        worst = float(np.nanmax(np.abs(errors))) if np.isfinite(errors).any() else 0.0
        err_norm = Normalize(-worst if worst > 0 else -1.0, worst if worst > 0 else 1.0)
    aspect = run.grid.ny / run.grid.nx
    panel_h = min(2.7 * aspect, 4.0)
    fig = Figure(figsize=(cols * (panel_h / aspect + 0.9) + 0.8, len(layers) * (panel_h + 0.75)
                          + 0.6), layout="constrained")
    grid_axes = fig.subplots(len(layers), cols, squeeze=False)
    what = "combined map" if model == COMBINED_MODEL else f"onboard {model}"
    for row, k in zip(grid_axes, layers, strict=True):
        grid = layer_grid(run, k)
        depth = f"{run.grid.depths_m[k]:g} m"
        maps = [run.truth_c[k]] if truth else []
        norm = temperature_norm(*maps, mean[k])
        image = None
        if truth:
            image = draw_map(row[0], grid, run.truth_c[k], cmap=temperature_cmap(), norm=norm,
                             title=f"truth at {depth}")
        title = f"estimate at {depth}"
        if maes is not None and np.isfinite(maes[k]):
            title += f", MAE {maes[k]:.4f} {DEGREE_C}"
        image = draw_map(row[cols - 2], grid, mean[k], cmap=temperature_cmap(), norm=norm,
                         title=title)
        fig.colorbar(image, ax=list(row[:cols - 1]), label=f"[{DEGREE_C}]", shrink=0.9,
                     pad=0.01)
        mean_sd = f"mean sd {np.nanmean(sd[k]):.4f} {DEGREE_C}"
        if truth:
            err_image = draw_map(row[-1], grid, mean[k] - run.truth_c[k], cmap=diverging_cmap(),
                                 norm=err_norm, title=f"error at {depth} ({mean_sd})")
            fig.colorbar(err_image, ax=row[-1], label=f"estimate - truth [{DEGREE_C}]",
                         shrink=0.9, pad=0.01)
        else:
            sd_image = draw_map(row[-1], grid, sd[k], cmap=spread_cmap(), norm=sd_norm,
                                title=f"sd at {depth}, {mean_sd}")
            fig.colorbar(sd_image, ax=row[-1], label=f"sd [{DEGREE_C}]", shrink=0.9, pad=0.01)
    label_map_axes(list(grid_axes.ravel()), cols)
    shown = f"layers {layers[0]}-{layers[-1]} of {run.grid.n_layers}"
    fig.suptitle(f"{title_prefix(run)}: the volume by depth layer ({shown}), {what}, "
                 f"{format_hours(t_s)}", fontsize="medium")
    return fig
