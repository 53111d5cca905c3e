"""What the post-mission figures take from a run folder: final predictions, vehicle positions,
the rows of one depth layer, the shared temperature scale and titles;
:class:`NothingToPlotError` when the run lacks it."""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np
from matplotlib.colors import Normalize

from auvsampler.analysis.style import temperature_norm
from auvsampler.runs.files import Table
from auvsampler.runs.reader import RunFolder


class NothingToPlotError(Exception):
    """The run folder lacks what a figure needs (the message says what)."""


def has_truth(run: RunFolder) -> bool:
    """Whether the run holds a true field (a real mission has none)."""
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


def layer_rows(run: RunFolder, table: Table, layer: int) -> Table:
    """The rows of a samples or cells table in one depth layer of the run's grid (a map draws
    one layer, so depths are never drawn over each other); ValueError for a layer it lacks."""
    run.grid.check_layers(layer)
    return table.where(table["layer"] == layer)


def layer_note(run: RunFolder, layer: int) -> str:
    """What a title says of the layer drawn: its depth when the grid has several, else ""."""
    if run.grid.n_layers == 1:
        return ""
    return f" at {run.grid.depths_m[layer]:g} m"


def temperature_scale(run: RunFolder) -> Normalize:
    """The shared colour scale: prior, truth, every snapshot mean and the bulk of the samples."""
    fields: list[np.ndarray | None] = [run.prior_c, run.truth_c]
    fields.extend(run.snapshots.mean_c.values())
    values = run.samples["value_c"]
    values = values[np.isfinite(values)]
    if values.size:
        fields.append(np.percentile(values, [0.5, 99.5]))
    return temperature_norm(*fields)


def title_prefix(run: RunFolder) -> str:
    """What every figure title starts with: the scenario's name."""
    return f"{run.scenario}"


def truth_label(run: RunFolder) -> str:
    """Name of the true field, with its time when the run records it."""
    if run.truth_time_posix_s is None:
        return "true temperature"
    when = datetime.fromtimestamp(run.truth_time_posix_s, UTC).strftime("%Y-%m-%d %H:%M UTC")
    return f"true temperature ({when})"
