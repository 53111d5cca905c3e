"""The run folder: everything one mission (simulated or real) leaves behind.

A run folder fully describes a mission, so it can be plotted, reported or compared later without
re-running anything. :class:`RunWriter` writes it while the mission runs; :class:`RunFolder`
reads it back as numpy arrays.

Layout (all times ``time_s`` are mission seconds; temperatures in degrees Celsius)::

    config.toml       the resolved mission configuration, verbatim text given by the caller
    grid.json         MissionGrid.to_dict() (with depths_m, the depth of each layer) and
                      format_version, the version of this layout (RUN_FORMAT_VERSION)
    fields.npz        prior_c, truth_c (nx, ny) float, NaN on land; land (nx, ny) bool;
                      optional truth_time_posix_s (scalar, POSIX seconds of the truth field);
                      volumes of a grid of several layers: prior_c, truth_c (n_layers, nx,
                      ny), NaN on each layer's land, layer_land (n_layers, nx, ny) bool,
                      depths_m (n_layers,); land stays the first layer's (nx, ny) mask
    samples.csv       time_s,vehicle,lat_deg,lon_deg,depth_m,east_m,north_m,ix,iy,layer,value_c,
                      qc_flag
                      every raw sample (ix = iy = -1 may mark a sample outside the grid;
                      layer: the grid's depth layer of depth_m; qc_flag: QARTOD 1 pass,
                      2 not evaluated, 3 suspect, 4 fail (not filed), 9 missing (no value))
    cells.csv         time_s,vehicle,sample_id,ix,iy,layer,value_c,noise_var_c2,n_samples,
                      holder,via,received_s
                      the per-cell observations assimilated, one row per map holding one:
                      vehicle is who measured it, holder whose map took it, via the vehicle it
                      came from (the holder for its own cells, a relaying peer for another's),
                      received_s when the holder got it (its own: when the cell closed)
    tracks.csv        time_s,vehicle,lat_deg,lon_deg,east_m,north_m,depth_m   (position fixes)
    decisions.jsonl   one JSON object per line: time_s, vehicle, iteration, cell [ix, iy],
                      waypoint [ix, iy] or null, target, stop_reason, planning_time_s, extras
    metrics.csv       time_s,model,mae_c,rmse_c,mae_hotspot_c,mean_sd_c,cells_sampled,distance_m,
                      mae_front_c,front_position_m,excursion_error
                      model is a vehicle name (its onboard model) or "combined"; the last
                      three judge the truth's features (auvsampler.mission.features); with
                      volume fields: the map columns are over the volume (every layer's sea
                      cells) and mae_c_layer0 .. mae_c_layer{n-1} follow, the MAE of each
                      layer (layer k at grid.json's depths_m[k]; NaN: no valid cell there)
    snapshots.npz     times_s (k,); per model M: "mean_c/M" and "sd_c/M" (k, nx, ny) float32,
                      NaN where a model has no snapshot at that time; with volume fields:
                      (k, n_layers, nx, ny)
    summary.json      the caller's summary dict (scenario, seed, mae_final, per_vehicle, ...);
                      "raw_samples": false in a folder written without samples.csv and
                      samples.nc (a sweep's ``--no-samples``)
    map.nc, samples.nc  the map and the samples as CF netCDF, written from the files above at
                      the end (:mod:`auvsampler.runs.export`)

``layer`` indexes grid.json's ``depths_m`` (0 for a one-layer grid). A reader dispatches on
grid.json's ``format_version``: a folder of this layout (1) has every column; one written before
versions (none: read as 0) may lack the columns of :data:`COLUMN_DEFAULTS`, which then read as
their defaults (``layer`` 0; ``holder``, ``via`` and ``received_s`` "", "" and NaN; the feature
metrics NaN; ``qc_flag`` 2); a version newer than this module's is refused. The fields and
snapshots of a one-layer grid are 2-D maps; folders of one layer written before the volume
columns existed read unchanged.

CSV files start with a header row, are appended one row at a time and flushed at least every
``flush_interval_s`` seconds, so a crash loses only the last few seconds; a reader drops a last
line cut short by such a crash, and ``RunWriter(..., append=True)`` resumes such a folder.
Snapshots are kept in memory and written at close (and, atomically, every
``snapshot_interval_s`` seconds of wall time while running).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

CONFIG_FILE = "config.toml"
GRID_FILE = "grid.json"
FIELDS_FILE = "fields.npz"
SAMPLES_FILE = "samples.csv"
CELLS_FILE = "cells.csv"
TRACKS_FILE = "tracks.csv"
DECISIONS_FILE = "decisions.jsonl"
METRICS_FILE = "metrics.csv"
SNAPSHOTS_FILE = "snapshots.npz"
SUMMARY_FILE = "summary.json"

COMBINED_MODEL = "combined"

RAW_SAMPLES_KEY = "raw_samples"
"""summary.json's key that is false in a folder written without its raw samples."""
NO_RAW_SAMPLES = "the run was written without its raw samples (a sweep's --no-samples)"
"""Why such a folder has no samples to draw or export."""


def written_with_samples(summary: Mapping[str, Any]) -> bool:
    """Whether a run's summary.json says its folder holds the raw samples (a folder written
    before the key existed does)."""
    return summary.get(RAW_SAMPLES_KEY) is not False

RUN_FORMAT_VERSION = 1
"""The version of the layout above, stored in grid.json (``format_version``)."""

# Column name -> type ("f" float, "i" int, "s" string), in file order.
SAMPLE_COLUMNS: dict[str, str] = {
    "time_s": "f", "vehicle": "s", "lat_deg": "f", "lon_deg": "f", "depth_m": "f",
    "east_m": "f", "north_m": "f", "ix": "i", "iy": "i", "layer": "i", "value_c": "f",
    "qc_flag": "i",
}
CELL_COLUMNS: dict[str, str] = {
    "time_s": "f", "vehicle": "s", "sample_id": "s", "ix": "i", "iy": "i", "layer": "i",
    "value_c": "f", "noise_var_c2": "f", "n_samples": "i", "holder": "s", "via": "s",
    "received_s": "f",
}
TRACK_COLUMNS: dict[str, str] = {
    "time_s": "f", "vehicle": "s", "lat_deg": "f", "lon_deg": "f", "east_m": "f",
    "north_m": "f", "depth_m": "f",
}
METRIC_COLUMNS: dict[str, str] = {
    "time_s": "f", "model": "s", "mae_c": "f", "rmse_c": "f", "mae_hotspot_c": "f",
    "mean_sd_c": "f", "cells_sampled": "i", "distance_m": "f", "mae_front_c": "f",
    "front_position_m": "f", "excursion_error": "f",
}
LAYER_MAE_PREFIX = "mae_c_layer"


def layer_metric_columns(n_layers: int) -> list[str]:
    """The per-layer metrics.csv columns of a grid of ``n_layers`` (none for one layer)."""
    return [f"{LAYER_MAE_PREFIX}{k}" for k in range(n_layers)] if n_layers > 1 else []


def metric_columns(n_layers: int) -> dict[str, str]:
    """metrics.csv's columns for a grid of ``n_layers``: METRIC_COLUMNS, then the layers'."""
    return {**METRIC_COLUMNS, **dict.fromkeys(layer_metric_columns(n_layers), "f")}


COLUMN_DEFAULTS: dict[str, Any] = {"layer": 0, "holder": "", "via": "", "received_s": math.nan,
                                   "mae_front_c": math.nan, "front_position_m": math.nan,
                                   "excursion_error": math.nan, "qc_flag": 2}
"""Columns a folder written before they existed lacks, and the value such a folder reads as."""
TABLE_FILES: dict[str, dict[str, str]] = {
    SAMPLES_FILE: SAMPLE_COLUMNS,
    CELLS_FILE: CELL_COLUMNS,
    TRACKS_FILE: TRACK_COLUMNS,
    METRICS_FILE: METRIC_COLUMNS,
}
RUN_FILES = (
    CONFIG_FILE, GRID_FILE, FIELDS_FILE, SAMPLES_FILE, CELLS_FILE, TRACKS_FILE,
    DECISIONS_FILE, METRICS_FILE, SNAPSHOTS_FILE, SUMMARY_FILE,
)


class RunFolderError(ValueError):
    """A run folder (or one file in it) is missing, corrupt or inconsistent."""


def checked_format_version(value: Any, newest: int, where: str,
                           error: type[Exception] = RunFolderError) -> int:
    """A stored ``format_version``: 0 when absent (written before versions), else a whole
    number from 1 to ``newest``; anything else raises ``error`` naming ``where``."""
    if value is None:
        return 0
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise error(f"{where}: format_version must be a whole number >= 1, got {value!r}")
    if value > newest:
        raise error(f"{where}: written in format {value}, newer than this auvsampler reads "
                    f"(up to {newest}); read it with a newer auvsampler")
    return value


# --------------------------------------------------------------------------------------------
# JSON helpers
# --------------------------------------------------------------------------------------------
def json_ready(value: Any) -> Any:
    """Plain-Python, strict-JSON version of a value (numpy scalars/arrays, tuples, NaN -> null)."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, list | tuple | set | frozenset):
        return [json_ready(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        x = float(value)
        return x if math.isfinite(x) else None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"cannot store {type(value).__name__} value {value!r} as JSON")


def _dumps(value: Any, **kwargs: Any) -> str:
    return json.dumps(json_ready(value), allow_nan=False, **kwargs)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)
