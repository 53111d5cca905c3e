"""What the post-mission figures take from a run folder: final predictions, vehicle positions,
the rows and maps of one depth layer, the shared temperature scale and titles;
:class:`NothingToPlotError` when the run lacks it.

A volume run (a grid of several layers with ``(n_layers, nx, ny)`` fields) is drawn on maps one
layer at a time: :func:`layer_map` takes a layer's map out of a field, :func:`layer_grid` gives
the grid with that layer's land.
"""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np
from matplotlib.colors import Normalize

from auvsampler.analysis.style import temperature_norm
from auvsampler.grid import MissionGrid
from auvsampler.runs import NO_RAW_SAMPLES, RunFolder, Table


class NothingToPlotError(Exception):
    """The run folder lacks what a figure needs (the message says what)."""


def is_volume(run: RunFolder) -> bool:
    """Whether the run's fields and snapshots are ``(n_layers, nx, ny)`` volumes."""
    return run.prior_c.ndim == 3


def map_land(run: RunFolder) -> np.ndarray:
    """The land mask of the run's fields: per layer for a volume, else the ``(nx, ny)`` one."""
    return run.grid.layer_land if is_volume(run) else run.land


def layer_map(run: RunFolder, values: np.ndarray, layer: int = 0) -> np.ndarray:
    """Layer ``layer``'s ``(nx, ny)`` map of a field of the run (a run that is no volume holds
    one map: that one); ValueError for a layer the grid lacks."""
    run.grid.check_layers(layer)
    return values[layer] if is_volume(run) else values


def layer_grid(run: RunFolder, layer: int = 0) -> MissionGrid:
    """The grid with layer ``layer``'s land as its land (what a map of that layer draws);
    ValueError for a layer the grid lacks."""
    run.grid.check_layers(layer)
    if layer == 0:
        return run.grid
    return run.grid.with_land(run.grid.layer_land[layer])


def has_truth(run: RunFolder) -> bool:
    """Whether the run holds a true field (a real mission has none)."""
    return bool(np.isfinite(run.truth_c[~map_land(run)]).any())


def final_predictions(run: RunFolder) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """The last snapshot of every model: {model: (time_s, mean_c, sd_c)}, combined first."""
    out = {}
    for model in run.snapshots.models:
        last = run.snapshots.last(model)
        if last is not None:
            out[model] = last
    return out


def no_samples(run: RunFolder) -> NothingToPlotError:
    """Why a figure of the raw samples has nothing to draw."""
    return NothingToPlotError("samples.csv holds no samples" if run.raw_samples
                              else NO_RAW_SAMPLES)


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


def temperature_scale(run: RunFolder, layer: int | None = None) -> Normalize:
    """The shared colour scale: prior, truth, every snapshot mean and the bulk of the samples
    (with ``layer``, of a volume: that layer's maps and samples only)."""
    fields: list[np.ndarray | None] = [run.prior_c, run.truth_c]
    fields.extend(run.snapshots.mean_c.values())
    values = run.samples["value_c"]
    if layer is not None and is_volume(run):
        fields = [None if f is None else np.asarray(f)[..., layer, :, :] for f in fields]
        values = values[run.samples["layer"] == layer]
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
