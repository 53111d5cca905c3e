"""The sweep's figure: the fleet map's MAE against mission time, mean and 95 % band per case."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy import stats

from auvsampler.analysis import DEGREE_C
from auvsampler.runs import COMBINED_MODEL, METRICS_FILE
from auvsampler.sweep.aggregate import CONFIDENCE, RunRecord

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FIGURE_FILE = "mae_over_time.png"


def read_mae_series(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(time_s, mae_c) of the combined model from a run's metrics.csv, in time order."""
    times, maes = [], []
    with open(Path(run_dir) / METRICS_FILE, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            if row.get("model") != COMBINED_MODEL:
                continue
            try:
                t, m = float(row["time_s"]), float(row["mae_c"])
            except (KeyError, TypeError, ValueError):
                continue  # a line cut short by a crash
            times.append(t)
            maes.append(m)
    order = np.argsort(times, kind="stable")
    return np.asarray(times, float)[order], np.asarray(maes, float)[order]


def band(series: Sequence[tuple[np.ndarray, np.ndarray]]
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Common times (those of the longest run), mean MAE and the 95 % t band at each time.

    Each run is interpolated onto the common times within its own span; the band is NaN where
    fewer than two runs reach.
    """
    longest = max(series, key=lambda s: (s[0][-1] if len(s[0]) else -math.inf, len(s[0])))
    t = longest[0]
    grid = np.full((len(series), len(t)), np.nan)
    for k, (ts, ms) in enumerate(series):
        if len(ts) == 0:
            continue
        inside = (t >= ts[0]) & (t <= ts[-1])
        grid[k, inside] = np.interp(t[inside], ts, ms)
    n = np.sum(np.isfinite(grid), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, np.nansum(grid, axis=0) / np.maximum(n, 1), np.nan)
        sd = np.sqrt(np.nansum((grid - mean) ** 2, axis=0) / np.maximum(n - 1, 1))
        tq = stats.t.ppf(0.5 + CONFIDENCE / 2, np.maximum(n - 1, 1))
        half = np.where(n >= 2, tq * sd / np.sqrt(np.maximum(n, 1)), np.nan)
    return t, mean, mean - half, mean + half


def plot_mae_over_time(records: Sequence[RunRecord], path: str | Path,
                       order: Sequence[str] | None = None, dpi: int = 120) -> Path:
    """Write the PNG (matplotlib without a display); returns its path."""
    out = Path(path)
    fig_mae_over_time(records, order).savefig(out, dpi=dpi)
    return out


def fig_mae_over_time(records: Sequence[RunRecord], order: Sequence[str] | None = None
                      ) -> Figure:
    """Per case the mean MAE over seeds against mission time and its 95 % band (drawn from 0
    at the least: an MAE is never negative, a t band of few seeds may reach below)."""
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    by_case: dict[str, list[RunRecord]] = {}
    for r in records:
        by_case.setdefault(r.case, []).append(r)
    cases = [c for c in (order or sorted(by_case)) if c in by_case]
    if not cases:
        raise ValueError("no finished runs to plot")
    fig = Figure(figsize=(10.0, 5.5), layout="constrained")
    ax = fig.add_subplot()
    cmap = colormaps["tab20" if len(cases) > 10 else "tab10"]
    drawn = 0
    for i, case in enumerate(cases):
        series = []
        for r in by_case[case]:
            try:
                ts, ms = read_mae_series(r.run_dir)
            except OSError:
                continue
            if len(ts):
                series.append((ts, ms))
        if not series:
            continue
        t, mean, low, high = band(series)
        colour = cmap(i % cmap.N)
        hours = t / 3600.0
        ax.plot(hours, mean, color=colour, lw=1.4, label=f"{case} (n={len(series)})")
        drawn += 1
        if np.isfinite(low).any():  # an MAE is >= 0: the band is drawn from 0 at the least
            ax.fill_between(hours, np.maximum(low, 0.0), high, color=colour, alpha=0.18, lw=0)
    if not drawn:
        raise ValueError("no run has a readable metrics.csv")
    ax.set_xlabel("mission time [h]")
    ax.set_ylabel(f"MAE of the fleet's map [{DEGREE_C}]")
    ax.set_title("MAE over time: mean over seeds and 95 % interval (Student t)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig
