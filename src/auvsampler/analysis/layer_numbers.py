"""The per-layer numbers of a volume run that the report and the comparison show: each layer's
depth and sea cells, the prior's MAE and each model's final MAE there.

They come from summary.json (``mae_prior_layers``, ``mae_final_layers`` of the combined map and
of each vehicle under ``per_vehicle``), else from the fields and the last metrics row of each
model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auvsampler.analysis.plot_data import has_truth, is_volume
from auvsampler.mission import layer_mae_c
from auvsampler.runs import COMBINED_MODEL, RunFolder, layer_metric_columns


@dataclass(frozen=True)
class LayerNumbers:
    """A volume run's numbers per depth layer (lists in layer order, NaN where unknown)."""

    depths_m: tuple[float, ...]
    sea_cells: tuple[int, ...]
    mae_prior_c: tuple[float, ...]
    mae_final_c: dict[str, tuple[float, ...]] = field(default_factory=dict)
    """Per model ("combined" first, then the vehicles'): the final MAE of each layer."""


def _numbers(values: Any, n: int) -> tuple[float, ...] | None:
    """``values`` as n finite-or-NaN floats, None unless it is a list of n numbers."""
    if not isinstance(values, list) or len(values) != n:
        return None
    if not all(v is None or (isinstance(v, int | float) and not isinstance(v, bool))
               for v in values):
        return None
    return tuple(math.nan if v is None else float(v) for v in values)


def _from_metrics(run: RunFolder, model: str, columns: list[str]) -> tuple[float, ...] | None:
    rows = run.metrics_for(model)
    if len(rows) == 0 or not all(c in rows for c in columns):
        return None
    return tuple(float(rows[c][-1]) for c in columns)


def layer_numbers(run: RunFolder) -> LayerNumbers | None:
    """The run's per-layer numbers; None for a run that maps one layer."""
    if not is_volume(run):
        return None
    grid = run.grid
    n = grid.n_layers
    nan = (math.nan,) * n
    summary = run.summary
    prior = _numbers(summary.get("mae_prior_layers"), n)
    if prior is None and has_truth(run):
        prior = tuple(layer_mae_c(run.truth_c, run.prior_c, grid.layer_land))
    columns = layer_metric_columns(n)
    listed = summary.get("per_vehicle")
    per_vehicle: dict[str, Any] = listed if isinstance(listed, dict) else {}
    final: dict[str, tuple[float, ...]] = {}
    for model in dict.fromkeys([COMBINED_MODEL, *run.vehicles, *run.models]):
        if model == COMBINED_MODEL:
            given = _numbers(summary.get("mae_final_layers"), n)
        else:
            stats = per_vehicle.get(model)
            given = _numbers(stats.get("mae_final_layers"), n) if isinstance(stats, dict) \
                else None
        values = given or _from_metrics(run, model, columns)
        if values is not None:
            final[model] = values
    return LayerNumbers(
        depths_m=grid.depths_m,
        sea_cells=tuple(int(c) for c in np.sum(~grid.layer_land, axis=(1, 2))),
        mae_prior_c=prior or nan,
        mae_final_c=final,
    )
