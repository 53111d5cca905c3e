"""The error and uncertainty of every model against mission time."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from auvsampler.analysis.plot_data import NothingToPlotError, has_truth, title_prefix
from auvsampler.analysis.style import DEGREE_C, model_colour
from auvsampler.runs.files import Table
from auvsampler.runs.layout import COMBINED_MODEL
from auvsampler.runs.reader import RunFolder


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
    fig.suptitle(f"{title_prefix(run)}: error and uncertainty over the mission",
                 fontsize="medium")
    return fig
