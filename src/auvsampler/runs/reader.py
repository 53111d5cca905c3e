"""Reads a run folder back into one object of numpy arrays (the layout:
:mod:`auvsampler.runs.layout`; each file's format: :mod:`auvsampler.runs.files`)."""

from __future__ import annotations

import copy
import functools
import math
import os
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.grid import MissionGrid
from auvsampler.runs.files import Table, read_json, read_json_lines, read_npz, read_table
from auvsampler.runs.layout import (
    CELL_COLUMNS,
    CELLS_FILE,
    COLUMN_DEFAULTS,
    COMBINED_MODEL,
    CONFIG_FILE,
    DECISIONS_FILE,
    FIELDS_FILE,
    GRID_FILE,
    METRICS_FILE,
    RUN_FILES,
    RUN_FORMAT_VERSION,
    SAMPLE_COLUMNS,
    SAMPLES_FILE,
    SNAPSHOTS_FILE,
    SUMMARY_FILE,
    TRACK_COLUMNS,
    TRACKS_FILE,
    RunFolderError,
    checked_format_version,
    layer_metric_columns,
    metric_columns,
    written_with_samples,
)


@dataclass
class Snapshots:
    """GP snapshots: ``times_s`` (k,) and per model ``mean_c[model]``, ``sd_c[model]`` (k, nx, ny)
    (a grid of several layers: (k, n_layers, nx, ny))."""

    times_s: np.ndarray
    mean_c: dict[str, np.ndarray] = field(default_factory=dict)
    sd_c: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def models(self) -> list[str]:
        return _order_models(self.mean_c)

    def __len__(self) -> int:
        return len(self.times_s)

    def last(self, model: str) -> tuple[float, np.ndarray, np.ndarray] | None:
        """The latest snapshot of ``model`` that holds data: (time_s, mean_c, sd_c), or None."""
        if model not in self.mean_c:
            return None
        mean = self.mean_c[model]
        for k in range(len(self.times_s) - 1, -1, -1):
            if np.isfinite(mean[k]).any():
                return float(self.times_s[k]), mean[k], self.sd_c[model][k]
        return None


def _order_models(names: Any) -> list[str]:
    """Model names with "combined" first, then the vehicles alphabetically."""
    names = set(names)
    return ([COMBINED_MODEL] if COMBINED_MODEL in names else []) + sorted(
        names - {COMBINED_MODEL}
    )


@functools.lru_cache(maxsize=8)
def _parsed_toml(text: str) -> dict[str, Any]:
    """A config.toml's text parsed (kept: callers get copies); raises TOMLDecodeError."""
    return tomllib.loads(text)


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    return read_json_lines(path, RunFolderError)


def _grid_with_fields_land(grid: MissionGrid, fields: dict[str, np.ndarray], path: Path
                           ) -> MissionGrid:
    """The grid with fields.npz's land masks (``land``, and ``layer_land`` of a volume)."""
    land = np.asarray(fields.get("land", grid.land), bool)
    if land.shape != grid.shape:
        raise RunFolderError(f"{path}: land has shape {land.shape}, grid is {grid.shape}")
    if "layer_land" not in fields:
        return grid if np.array_equal(land, grid.land) else grid.with_land(land)
    layer_land = np.asarray(fields["layer_land"], bool)
    if layer_land.shape != grid.volume_shape:
        raise RunFolderError(f"{path}: layer_land has shape {layer_land.shape}, the grid's "
                             f"volume is {grid.volume_shape}")
    try:
        return grid.with_land(land, layer_land)
    except ValueError as exc:
        raise RunFolderError(f"{path}: {exc}") from exc


@dataclass
class RunFolder:
    """One run folder read back into memory (see the module docstring for the layout).

    ``prior_c`` and ``truth_c`` are ``(nx, ny)`` maps (a one-layer grid, or a folder that
    stored the first layer's maps only) or ``(n_layers, nx, ny)`` volumes (``grid.layer_land``
    their land masks; snapshots are then volumes too); ``land`` is always the first layer's
    ``(nx, ny)`` mask.
    """

    path: Path
    config_text: str
    grid: MissionGrid
    prior_c: np.ndarray
    truth_c: np.ndarray
    land: np.ndarray
    truth_time_posix_s: float | None
    samples: Table
    cells: Table
    tracks: Table
    decisions: list[dict[str, Any]]
    metrics: Table
    snapshots: Snapshots
    summary: dict[str, Any]
    format_version: int = RUN_FORMAT_VERSION
    """grid.json's ``format_version`` (0: written before versions)."""
    raw_samples: bool = True
    """Whether the folder was written with its raw samples (samples.csv)."""

    @classmethod
    def load(cls, path: str | os.PathLike[str], samples: Table | None = None) -> RunFolder:
        """Read a run folder; raises :class:`RunFolderError` naming the file at fault.
        ``samples``: samples.csv as already read (its writer kept it), not read again."""
        root = Path(path)
        if not root.exists():
            raise RunFolderError(f"run folder {root} does not exist")
        if not root.is_dir():
            raise RunFolderError(f"{root} is not a directory (a run folder is expected)")
        if not (root / GRID_FILE).exists():
            present = [n for n in RUN_FILES if (root / n).exists()]
            what = "is not a run folder" if not present else "is incomplete"
            raise RunFolderError(f"{root} {what}: {GRID_FILE} is missing")
        grid_dict = read_json(root / GRID_FILE)
        try:
            grid = MissionGrid.from_dict(grid_dict)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise RunFolderError(f"{root / GRID_FILE}: not a mission grid ({exc})") from exc

        fields = read_npz(root / FIELDS_FILE) if (root / FIELDS_FILE).exists() else {}
        version = checked_format_version(grid_dict.get("format_version"), RUN_FORMAT_VERSION,
                                         str(root / GRID_FILE))
        # a folder of a versioned layout has every column; one written before may lack some
        legacy = COLUMN_DEFAULTS if version == 0 else {}
        grid = _grid_with_fields_land(grid, fields, root / FIELDS_FILE)
        volume = grid.n_layers > 1 and "prior_c" in fields and np.ndim(fields["prior_c"]) == 3
        shape = grid.volume_shape if volume else grid.shape
        nan_map = np.full(shape, np.nan)
        prior = np.asarray(fields.get("prior_c", nan_map), float)
        truth = np.asarray(fields.get("truth_c", nan_map), float)
        for name, arr in (("prior_c", prior), ("truth_c", truth)):
            if arr.shape != shape:
                raise RunFolderError(
                    f"{root / FIELDS_FILE}: {name} has shape {arr.shape}, grid is {shape}"
                )
        land = grid.land
        n_maps = grid.n_layers if volume else 1
        tt = fields.get("truth_time_posix_s")
        truth_time = float(tt) if tt is not None else None

        config_path = root / CONFIG_FILE
        try:
            config_text = config_path.read_text(encoding="utf-8") if config_path.exists() else ""
        except (OSError, UnicodeDecodeError) as exc:
            raise RunFolderError(f"{config_path}: cannot read ({exc})") from exc
        summary_path = root / SUMMARY_FILE
        summary = read_json(summary_path) if summary_path.exists() else {}
        if not isinstance(summary, dict):
            raise RunFolderError(f"{summary_path}: expected a JSON object")

        snapshots = Snapshots(np.array([], float))
        if (root / SNAPSHOTS_FILE).exists():
            data = read_npz(root / SNAPSHOTS_FILE)
            times = np.asarray(data.get("times_s", np.array([], float)), float)
            snapshots = Snapshots(times)
            for key, arr in data.items():
                kind, _, model = key.partition("/")
                if kind not in ("mean_c", "sd_c") or not model:
                    continue
                if arr.shape != (len(times), *shape):
                    raise RunFolderError(
                        f"{root / SNAPSHOTS_FILE}: {key} has shape {arr.shape}, expected "
                        f"{(len(times), *shape)}"
                    )
                getattr(snapshots, kind)[model] = arr.astype(float)
            if set(snapshots.mean_c) != set(snapshots.sd_c):
                raise RunFolderError(f"{root / SNAPSHOTS_FILE}: mean_c and sd_c models differ")

        return cls(
            path=root,
            config_text=config_text,
            grid=grid,
            prior_c=prior,
            truth_c=truth,
            land=land,
            truth_time_posix_s=truth_time,
            samples=samples if samples is not None else read_table(
                root / SAMPLES_FILE, SAMPLE_COLUMNS, legacy),
            cells=read_table(root / CELLS_FILE, CELL_COLUMNS, legacy),
            tracks=read_table(root / TRACKS_FILE, TRACK_COLUMNS),
            decisions=_read_jsonl(root / DECISIONS_FILE),
            metrics=read_table(root / METRICS_FILE, metric_columns(n_maps),
                               {**legacy,
                                **dict.fromkeys(layer_metric_columns(n_maps), math.nan)}),
            snapshots=snapshots,
            summary=summary,
            format_version=version,
            raw_samples=written_with_samples(summary),
        )

    # -- derived views ----------------------------------------------------------------------
    @property
    def config(self) -> dict[str, Any]:
        """config.toml parsed; an empty dict (with a warning) if it is missing or not TOML."""
        if not self.config_text.strip():
            return {}
        try:
            # a copy of the text's one parse: the netCDF export asks for it eight times
            return copy.deepcopy(_parsed_toml(self.config_text))
        except tomllib.TOMLDecodeError as exc:
            warnings.warn(f"{self.path / CONFIG_FILE}: not valid TOML ({exc})", stacklevel=2)
            return {}

    @property
    def vehicles(self) -> list[str]:
        """Vehicle names: the summary's list, else every name seen in samples/tracks/cells."""
        listed = self.summary.get("vehicles")
        if isinstance(listed, list) and listed and all(isinstance(v, str) for v in listed):
            return list(listed)
        if isinstance(listed, dict) and listed:
            return [str(v) for v in listed]
        seen: set[str] = set()
        for table in (self.samples, self.tracks, self.cells):
            seen.update(str(v) for v in np.unique(table["vehicle"]))
        per_vehicle = self.summary.get("per_vehicle")
        if isinstance(per_vehicle, dict):
            seen.update(str(v) for v in per_vehicle)
        return sorted(seen)

    @property
    def models(self) -> list[str]:
        """Model names found in metrics or snapshots, "combined" first."""
        return _order_models(set(np.unique(self.metrics["model"]).tolist()) | set(
            self.snapshots.mean_c
        ))

    @property
    def scenario(self) -> str:
        """The scenario name from the summary, else the config, else the folder name."""
        name = self.summary.get("scenario")
        if isinstance(name, str) and name:
            return name
        cfg = self.config
        for key in ("scenario", "name"):
            if isinstance(cfg.get(key), str) and cfg[key]:
                return cfg[key]
        mission = cfg.get("mission")
        if isinstance(mission, dict) and isinstance(mission.get("name"), str):
            return mission["name"]
        return self.path.resolve().name

    @property
    def communication_mode(self) -> str:
        """The config's ``[communication] mode`` ("none", "perfect", "link"), else the summary's
        ``communication``, else "unknown"."""
        comm = self.config.get("communication")
        if isinstance(comm, dict):
            mode = comm.get("mode")
            if isinstance(mode, str) and mode.strip():
                return mode.strip().lower()
        if isinstance(comm, str) and comm.strip():
            return comm.strip().lower()
        mode = self.summary.get("communication")
        if isinstance(mode, str) and mode.strip():
            return mode.strip().lower()
        return "unknown"

    def metrics_for(self, model: str) -> Table:
        """The metrics rows of one model, in time order."""
        return self.metrics.select("model", model)

    @property
    def duration_s(self) -> float:
        """Mission length: the summary's sim_seconds, else the last time stamp seen."""
        value = self.summary.get("sim_seconds")
        if isinstance(value, int | float) and math.isfinite(value):
            return float(value)
        ends = [float(t["time_s"].max()) for t in (self.samples, self.tracks, self.metrics)
                if len(t)]
        if len(self.snapshots):
            ends.append(float(self.snapshots.times_s.max()))
        return max(ends) if ends else 0.0
