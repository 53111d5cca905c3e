"""The error and uncertainty of every model against mission time (a volume run adds the MAE of
each depth layer of the combined map)."""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from auvsampler.analysis.plot_data import NothingToPlotError, has_truth, map_land, title_prefix
from auvsampler.analysis.style import DEGREE_C, model_colour
from auvsampler.runs import COMBINED_MODEL, RunFolder, Table, layer_metric_columns


def _same_metrics(a: Table, b: Table) -> bool:
    if len(a) != len(b) or len(a) == 0:
        return False
    return all(np.allclose(a[c], b[c], rtol=0.0, atol=1e-9, equal_nan=True)
               for c in ("time_s", "mae_c", "rmse_c", "mean_sd_c"))


def _layer_columns(run: RunFolder) -> list[str]:
    """metrics.csv's per-layer MAE columns of the run (none for one layer)."""
    columns = layer_metric_columns(run.grid.n_layers)
    return columns if columns and all(c in run.metrics for c in columns) else []


def _draw_layers(ax: Axes, run: RunFolder, columns: list[str]) -> None:
    """The combined map's MAE of each layer over time, shallow (light) to deep (dark)."""
    rows = run.metrics_for(COMBINED_MODEL)
    if len(rows) == 0:
        rows = run.metrics_for(run.models[0])
    shades = colormaps["viridis_r"](np.linspace(0.1, 0.95, len(columns)))
    for k, (col, shade) in enumerate(zip(columns, shades, strict=True)):
        ax.plot(rows["time_s"] / 3600.0, rows[col], color=shade, linewidth=1.4,
                label=f"{run.grid.depths_m[k]:g} m")
    ax.set_ylabel(f"MAE per layer [{DEGREE_C}]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", ncol=min(6, len(columns)), title="combined map, layer at")


def fig_metrics(run: RunFolder) -> Figure:
    """MAE, RMSE and mean posterior sd against mission time, one line per model (over the
    volume for a volume run, with a panel of each layer's MAE below)."""
    if len(run.metrics) == 0:
        raise NothingToPlotError("metrics.csv holds no rows")
    vehicles = run.vehicles
    layers = _layer_columns(run)
    fig = Figure(figsize=(8.0, 9.6 if layers else 7.4), layout="constrained")
    axes = fig.subplots(4 if layers else 3, 1, sharex=True)
    panels = (("mae_c", "MAE"), ("rmse_c", "RMSE"), ("mean_sd_c", "mean posterior sd"))
    prior_mae = prior_rmse = None
    land = map_land(run)
    if has_truth(run) and np.isfinite(run.prior_c[~land]).any():
        prior_err = (run.prior_c - run.truth_c)[~land]
        prior_err = prior_err[np.isfinite(prior_err)]
        prior_mae = float(np.mean(np.abs(prior_err)))
        prior_rmse = float(np.sqrt(np.mean(prior_err**2)))
    combined = run.metrics_for(COMBINED_MODEL)
    for ax, (col, label) in zip(axes[:3], panels, strict=True):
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
    if layers:
        _draw_layers(axes[3], run, layers)
    axes[-1].set_xlabel("mission time [h]")
    handles, labels = axes[0].get_legend_handles_labels()  # below the panels: over none
    fig.legend(handles, labels, loc="outside lower center", fontsize="small", ncol=2,
               frameon=False)
    fig.suptitle(f"{title_prefix(run)}: error and uncertainty over the mission",
                 fontsize="medium")
    return fig
