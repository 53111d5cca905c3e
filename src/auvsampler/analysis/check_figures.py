"""What a scientist checks first: the temperature each vehicle measured against time, and
whether the final map is right and honest about its uncertainty (predicted against true with
the 1:1 line; the error in units of the map's own sd against the standard normal)."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from auvsampler.analysis.plot_data import (
    NothingToPlotError,
    final_predictions,
    has_truth,
    no_samples,
    title_prefix,
)
from auvsampler.analysis.style import DEGREE_C, vehicle_colour
from auvsampler.runs import COMBINED_MODEL, RunFolder


def fig_measured(run: RunFolder) -> Figure:
    """One panel per vehicle: every sample's temperature against mission time (a volume run
    colours them by depth)."""
    samples = run.samples
    vehicles = [v for v in run.vehicles if len(samples.select("vehicle", v))]
    if not vehicles:
        raise no_samples(run)
    volume = run.grid.n_layers > 1
    fig = Figure(figsize=(8.0, 1.2 + 2.2 * len(vehicles)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(vehicles), 1, sharex=True, sharey=True))
    depth_max = float(np.nanmax(samples["depth_m"])) if volume else 0.0
    dots = None
    for ax, vehicle in zip(axes, vehicles, strict=True):
        rows = samples.select("vehicle", vehicle)
        hours = rows["time_s"] / 3600.0
        if volume:
            dots = ax.scatter(hours, rows["value_c"], c=rows["depth_m"], s=3, cmap="viridis_r",
                              vmin=0.0, vmax=max(depth_max, 1.0), linewidths=0)
        else:
            ax.plot(hours, rows["value_c"], color=vehicle_colour(run.vehicles, vehicle),
                    linewidth=1.0)
        ax.set_title(f"{vehicle}: {len(rows):,} samples", fontsize="small", loc="left")
        ax.set_ylabel(f"temperature [{DEGREE_C}]")
        ax.grid(True, alpha=0.3)
    if dots is not None:
        bar = fig.colorbar(dots, ax=list(axes), shrink=0.9)
        bar.set_label("sample depth [m]")
        bar.ax.invert_yaxis()
    axes[-1].set_xlabel("mission time [h]")
    fig.suptitle(f"{title_prefix(run)}: measured temperature against time", fontsize="medium")
    return fig


def _final_map(run: RunFolder) -> tuple[str, float, np.ndarray, np.ndarray]:
    final = final_predictions(run)
    if not final:
        raise NothingToPlotError("snapshots.npz holds no map")
    model = COMBINED_MODEL if COMBINED_MODEL in final else next(iter(final))
    t, mean, sd = final[model]
    return model, t, np.asarray(mean, float), np.asarray(sd, float)


def fig_calibration(run: RunFolder) -> Figure:
    """The final map against the truth at every sea cell (every layer): predicted against true
    with the 1:1 line (and the prior's cloud beside it), and the error divided by the map's
    sd against the standard normal: a map honest about its uncertainty has 68 % of its cells
    within 1 sd and 95 % within 2."""
    if not has_truth(run):
        raise NothingToPlotError("the run holds no true field")
    model, t, mean, sd = _final_map(run)
    truth = np.asarray(run.truth_c, float).reshape(mean.shape)
    prior = np.asarray(run.prior_c, float).reshape(mean.shape)
    ok = np.isfinite(mean) & np.isfinite(truth) & np.isfinite(sd) & (sd > 0)
    if not ok.any():
        raise NothingToPlotError("no sea cell has both a map value and a true value")
    fig = Figure(figsize=(10.0, 4.6), layout="constrained")
    ax_pt, ax_z = fig.subplots(1, 2)
    lo = float(np.nanmin([truth[ok].min(), mean[ok].min()]))
    hi = float(np.nanmax([truth[ok].max(), mean[ok].max()]))
    pad = 0.03 * (hi - lo or 1.0)
    with_prior = np.isfinite(prior) & ok
    ax_pt.scatter(truth[with_prior], prior[with_prior], s=5, color="#ff7f0e", alpha=0.45,
                  linewidths=0, label="prior", rasterized=True)
    ax_pt.scatter(truth[ok], mean[ok], s=5, color="#1f77b4", alpha=0.45, linewidths=0,
                  label=f"final map ({format_hours_short(t)})", rasterized=True)
    ax_pt.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color="black", linewidth=1.0,
               label="1:1")
    ax_pt.set_xlim(lo - pad, hi + pad)
    ax_pt.set_ylim(lo - pad, hi + pad)
    ax_pt.set_aspect("equal")
    ax_pt.set_xlabel(f"true temperature [{DEGREE_C}]")
    ax_pt.set_ylabel(f"predicted temperature [{DEGREE_C}]")
    mae = float(np.mean(np.abs(mean[ok] - truth[ok])))
    ax_pt.set_title(f"predicted against true, {int(ok.sum()):,} sea cells; MAE {mae:.4f} "
                    f"{DEGREE_C}", fontsize="small")
    legend = ax_pt.legend(fontsize="small", loc="upper left", markerscale=3)
    for handle in legend.legend_handles:
        handle.set_alpha(1.0)
    ax_pt.grid(True, alpha=0.3)
    z = (mean[ok] - truth[ok]) / sd[ok]
    edges = np.linspace(-5.0, 5.0, 41)
    ax_z.hist(np.clip(z, -5.0, 5.0), bins=edges, density=True, color="#1f77b4", alpha=0.7,
              label="final map (beyond 5 counted at 5)")
    x = np.linspace(-5.0, 5.0, 201)
    ax_z.plot(x, np.exp(-0.5 * x**2) / math.sqrt(2 * math.pi), color="black", linewidth=1.2,
              label="standard normal (honest sd)")
    within1 = float(np.mean(np.abs(z) <= 1.0))
    within2 = float(np.mean(np.abs(z) <= 2.0))
    ax_z.set_title(f"error / sd: {100 * within1:.0f} % within 1 sd (68 % if honest), "
                   f"{100 * within2:.0f} % within 2 (95 %)", fontsize="small")
    ax_z.set_xlabel("(predicted - true) / posterior sd")
    ax_z.set_ylabel("density")
    ax_z.legend(fontsize="small", loc="upper left")
    ax_z.grid(True, alpha=0.3)
    who = "combined map" if model == COMBINED_MODEL else f"onboard map of {model}"
    fig.suptitle(f"{title_prefix(run)}: is the {who} right, and honest about its "
                 "uncertainty?", fontsize="medium")
    return fig


def format_hours_short(time_s: float) -> str:
    return f"t = {time_s / 3600.0:.2f} h"
