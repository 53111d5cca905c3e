"""Side-by-side comparison of run folders (the thesis's Table 5.2, with more columns).

A volume run's MAE, RMSE and hotspot MAE are over the volume; its row adds the final MAE of each
depth layer (``layer_depths_m``, ``mae_final_layers_c``), which the table shows as a column per
depth (the union of the runs' depths) after the others.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
from matplotlib.figure import Figure

from auvsampler.analysis.layer_numbers import layer_numbers
from auvsampler.analysis.plot_data import is_volume, map_land
from auvsampler.analysis.style import DEGREE_C
from auvsampler.mission import mae_c, time_mean
from auvsampler.runs import COMBINED_MODEL, RunFolder, Table

# (row key, column header, format) in table order
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("run", "run", "s"),
    ("scenario", "scenario", "s"),
    ("vehicles", "vehicles", "d"),
    ("communication", "comm.", "s"),
    ("hours", "hours", ".2f"),
    ("cells_sampled", "cells", "d"),
    ("mae_prior_c", "prior MAE", ".5f"),
    ("mae_final_c", "MAE", ".5f"),
    ("rmse_final_c", "RMSE", ".5f"),
    ("mae_hotspot_final_c", "hotspot MAE", ".5f"),
    ("mae_time_mean_c", "time-mean MAE", ".5f"),
    ("mae_front_final_c", "front MAE", ".5f"),
    ("front_position_final_m", "front position", ".0f"),
    ("excursion_error_final", "excursion", ".3f"),
    ("truth", "truth", "s"),
)


def _number(value: Any) -> float:
    """A finite float from a summary value, else NaN (missing, null or not a number)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    return float(value) if math.isfinite(value) else math.nan


def _reference_model(run: RunFolder) -> str | None:
    models = run.models
    if not models:
        return None
    return COMBINED_MODEL if COMBINED_MODEL in models else models[0]


def comparison_row(run: RunFolder, label: str | None = None) -> dict[str, Any]:
    """One table row: the run's summary values, filled from its metrics where the summary lacks."""
    s = run.summary
    model = _reference_model(run)
    found = run.metrics_for(model) if model else None
    has_rows = found is not None and len(found) > 0
    rows = cast(Table, found)  # read below only when has_rows

    def from_summary_or(key: str, fallback: Any) -> float:
        value = _number(s.get(key))
        if math.isnan(value):
            try:
                value = _number(fallback() if callable(fallback) else fallback)
            except ValueError:
                value = math.nan
        return value

    cells = from_summary_or(
        "cells_sampled",
        lambda: len({(int(a), int(b)) for a, b in zip(run.cells["ix"], run.cells["iy"],
                                                        strict=True)}),
    )
    row = {
        "run": label or run.path.resolve().name,
        "scenario": run.scenario,
        "vehicles": len(run.vehicles),
        "vehicle_names": list(run.vehicles),
        "communication": run.communication_mode,
        "hours": run.duration_s / 3600.0,
        "cells_sampled": int(cells) if math.isfinite(cells) else None,
        "mae_prior_c": from_summary_or("mae_prior", lambda: mae_c(run.truth_c, run.prior_c,
                                                                  map_land(run))),
        "mae_final_c": from_summary_or("mae_final", lambda: rows["mae_c"][-1] if has_rows
                                       else math.nan),
        "rmse_final_c": from_summary_or("rmse_final", lambda: rows["rmse_c"][-1] if has_rows
                                        else math.nan),
        "mae_hotspot_final_c": from_summary_or(
            "mae_hotspot_final", lambda: rows["mae_hotspot_c"][-1] if has_rows else math.nan),
        "mae_time_mean_c": from_summary_or(
            "mae_time_mean", lambda: time_mean(rows["time_s"], rows["mae_c"]) if has_rows
            else math.nan),
    }
    row["mae_front_final_c"] = from_summary_or(
        "mae_front_final", lambda: rows["mae_front_c"][-1] if has_rows else math.nan)
    row["front_position_final_m"] = from_summary_or(
        "front_position_final_m", lambda: rows["front_position_m"][-1] if has_rows
        else math.nan)
    row["excursion_error_final"] = from_summary_or(
        "excursion_error_final", lambda: rows["excursion_error"][-1] if has_rows else math.nan)
    row["truth"] = truth_label(s.get("truth"), run.truth_time_posix_s)
    if isinstance(s.get("truth"), dict):
        row["truth_source"] = dict(s["truth"])
    numbers = layer_numbers(run)
    if numbers is not None:
        final = numbers.mae_final_c.get(model or COMBINED_MODEL, (math.nan,) * len(
            numbers.depths_m))
        row["layer_depths_m"] = list(numbers.depths_m)
        row["mae_final_layers_c"] = list(final)
    return row


def truth_label(truth: Any, truth_time_posix_s: float | None = None) -> str:
    """Short text of where a run's truth came from: its file's name and time, and how far its
    water was moved (``samples.nc 2016-01-14T02:00Z +1.5/-0.8 km``)."""
    from pathlib import Path

    from auvsampler.mission import iso_utc

    if not isinstance(truth, dict):
        if truth_time_posix_s is None or not math.isfinite(truth_time_posix_s):
            return "-"
        return iso_utc(truth_time_posix_s).replace(":00Z", "Z")
    text = f"{Path(str(truth.get('file', '?'))).name} {str(truth.get('time', '?'))}"
    text = text.replace(":00Z", "Z")
    moved = [float(v) for v in truth.get("displace_m") or (0.0, 0.0)]
    if any(moved):
        text += f" {moved[0] / 1e3:+.1f}/{moved[1] / 1e3:+.1f} km"
    if truth.get("prior_until"):
        text += f" (prior to {str(truth['prior_until']).replace(':00Z', 'Z')})"
    return text


def _cell(value: Any, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return format(value, fmt) if fmt != "s" else str(value)


def _layer_cells(rows: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """The per-depth final MAE columns of the volume runs: headers, and each row's cells."""
    depths = sorted({d for r in rows for d in r.get("layer_depths_m", ())})
    headers = [f"MAE {d:g} m [{DEGREE_C}]" for d in depths]
    cells = []
    for r in rows:
        by_depth = dict(zip(r.get("layer_depths_m", ()), r.get("mae_final_layers_c", ()),
                            strict=True))
        cells.append([_cell(by_depth.get(d), ".5f") for d in depths])
    return headers, cells


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """A plain-text table with aligned columns; temperatures in degrees Celsius (volume runs:
    a final-MAE column per depth layer after the others)."""
    units = {"_c": f" [{DEGREE_C}]", "_m": " [m]"}
    headers = [h + units.get(key[-2:], "") for key, h, _ in COLUMNS]
    body = [[_cell(r.get(key), fmt) for key, _, fmt in COLUMNS] for r in rows]
    numeric = [fmt != "s" for _, _, fmt in COLUMNS]
    layer_headers, layer_cells = _layer_cells(rows)
    headers += layer_headers
    body = [b + extra for b, extra in zip(body, layer_cells, strict=True)]
    numeric += [True] * len(layer_headers)
    widths = [max(len(h), *(len(b[j]) for b in body)) if body else len(h)
              for j, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(c.rjust(w) if num else c.ljust(w)
                         for c, w, num in zip(cells, widths, numeric, strict=True)).rstrip()

    out = [line(headers), "  ".join("-" * w for w in widths)]
    out.extend(line(b) for b in body)
    return "\n".join(out)


def fig_compare(runs: Sequence[RunFolder], labels: Sequence[str] | None = None) -> Figure:
    """MAE of each run's combined model against mission time, one line per run."""
    labels = list(labels) if labels is not None else [r.path.resolve().name for r in runs]
    fig = Figure(figsize=(8.0, 4.6), layout="constrained")
    ax = fig.subplots()
    drawn = 0
    for run, label in zip(runs, labels, strict=True):
        model = _reference_model(run)
        if model is None:
            continue
        rows = run.metrics_for(model)
        if len(rows) == 0:
            continue
        suffix = "" if model == COMBINED_MODEL else f" ({model})"
        if is_volume(run):
            suffix += f", over {run.grid.n_layers} layers"
        (line,) = ax.plot(rows["time_s"] / 3600.0, rows["mae_c"], linewidth=1.6,
                          label=f"{label}{suffix}: {run.communication_mode}, "
                                f"{len(run.vehicles)} AUV")
        prior = _number(run.summary.get("mae_prior"))
        if not math.isnan(prior):
            ax.axhline(prior, color=line.get_color(), linestyle=":", linewidth=0.9)
        drawn += 1
    if drawn == 0:
        ax.text(0.5, 0.5, "no metrics in any run", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_xlabel("mission time [h]")
    ax.set_ylabel(f"MAE of the combined model [{DEGREE_C}]")
    ax.grid(True, alpha=0.3)
    if drawn:
        ax.legend(fontsize="small")
    ax.set_title("MAE over mission time (dotted: each run's prior MAE)", fontsize="medium")
    return fig


def _json_value(value: Any) -> Any:
    if isinstance(value, list):
        return [_json_value(v) for v in value]
    return None if isinstance(value, float) and not np.isfinite(value) else value


def json_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows with NaN replaced by None, ready for strict JSON."""
    return [{k: _json_value(v) for k, v in r.items()} for r in rows]
