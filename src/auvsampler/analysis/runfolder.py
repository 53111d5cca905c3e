"""The run folder: everything one mission (simulated or real) leaves behind.

A run folder fully describes a mission, so it can be plotted, reported or compared later without
re-running anything. :class:`RunWriter` writes it while the mission runs; :class:`RunFolder`
reads it back as numpy arrays.

Layout (all times ``time_s`` are mission seconds; temperatures in degrees Celsius)::

    config.toml       the resolved mission configuration, verbatim text given by the caller
    grid.json         MissionGrid.to_dict()
    fields.npz        prior_c, truth_c (nx, ny) float, NaN on land; land (nx, ny) bool;
                      optional truth_time_posix_s (scalar, POSIX seconds of the truth field)
    samples.csv       time_s,vehicle,lat_deg,lon_deg,depth_m,east_m,north_m,ix,iy,value_c
                      every raw sample (ix = iy = -1 may mark a sample outside the grid)
    cells.csv         time_s,vehicle,sample_id,ix,iy,value_c,noise_var_c2,n_samples
                      the per-cell observations assimilated; vehicle is who measured it
    tracks.csv        time_s,vehicle,lat_deg,lon_deg,east_m,north_m,depth_m   (position fixes)
    decisions.jsonl   one JSON object per line: time_s, vehicle, iteration, cell [ix, iy],
                      waypoint [ix, iy] or null, target, stop_reason, planning_time_s, extras
    metrics.csv       time_s,model,mae_c,rmse_c,mae_hotspot_c,mean_sd_c,cells_sampled,distance_m
                      model is a vehicle name (its onboard model) or "combined"
    snapshots.npz     times_s (k,); per model M: "mean_c/M" and "sd_c/M" (k, nx, ny) float32,
                      NaN where a model has no snapshot at that time
    summary.json      the caller's summary dict (scenario, seed, mae_final, per_vehicle, ...)

CSV files start with a header row, are appended one row at a time and flushed at least every
``flush_interval_s`` seconds, so a crash loses only the last few seconds; a reader drops a last
line cut short by such a crash, and ``RunWriter(..., append=True)`` resumes such a folder.
Snapshots are kept in memory and written at close (and, atomically, every
``snapshot_interval_s`` seconds of wall time while running).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import threading
import time
import tomllib
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.grid import MissionGrid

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

# Column name -> type ("f" float, "i" int, "s" string), in file order.
SAMPLE_COLUMNS: dict[str, str] = {
    "time_s": "f", "vehicle": "s", "lat_deg": "f", "lon_deg": "f", "depth_m": "f",
    "east_m": "f", "north_m": "f", "ix": "i", "iy": "i", "value_c": "f",
}
CELL_COLUMNS: dict[str, str] = {
    "time_s": "f", "vehicle": "s", "sample_id": "s", "ix": "i", "iy": "i", "value_c": "f",
    "noise_var_c2": "f", "n_samples": "i",
}
TRACK_COLUMNS: dict[str, str] = {
    "time_s": "f", "vehicle": "s", "lat_deg": "f", "lon_deg": "f", "east_m": "f",
    "north_m": "f", "depth_m": "f",
}
METRIC_COLUMNS: dict[str, str] = {
    "time_s": "f", "model": "s", "mae_c": "f", "rmse_c": "f", "mae_hotspot_c": "f",
    "mean_sd_c": "f", "cells_sampled": "i", "distance_m": "f",
}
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


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------
class RunWriter:
    """Writes one run folder while a mission runs. Thread-safe; use as a context manager.

    ``overwrite=False`` refuses a folder that already holds files; ``overwrite=True`` removes
    the run files listed in this module's layout (and nothing else) before writing.
    ``append=True`` resumes a folder left by an earlier (perhaps crashed) writer of the same
    mission: rows are added after the existing ones (a last line cut short is removed first) and
    the existing snapshots are kept.
    """

    def __init__(
        self,
        out_dir: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        append: bool = False,
        flush_interval_s: float = 2.0,
        snapshot_interval_s: float = 60.0,
    ) -> None:
        if overwrite and append:
            raise ValueError("choose overwrite or append, not both")
        self.path = Path(out_dir)
        if self.path.exists() and not self.path.is_dir():
            raise RunFolderError(f"run folder {self.path} exists and is not a directory")
        if self.path.is_dir() and any(self.path.iterdir()) and not append:
            if not overwrite:
                raise RunFolderError(
                    f"run folder {self.path} is not empty; choose another folder, or replace "
                    "it (sim: --overwrite)"
                )
            for name in RUN_FILES:
                (self.path / name).unlink(missing_ok=True)
        self.path.mkdir(parents=True, exist_ok=True)
        self.flush_interval_s = float(flush_interval_s)
        self.snapshot_interval_s = float(snapshot_interval_s)
        self._lock = threading.RLock()
        self._closed = False
        self._files: dict[str, Any] = {}
        self._writers: dict[str, Any] = {}
        for name, columns in TABLE_FILES.items():
            fresh = not append or _prepare_append(self.path / name, list(columns))
            fh = open(self.path / name, "w" if fresh else "a",  # noqa: SIM115
                      newline="", encoding="utf-8")
            writer = csv.writer(fh, lineterminator="\n")
            if fresh:
                writer.writerow(list(columns))
            self._files[name] = fh
            self._writers[name] = writer
        if append:
            _prepare_append(self.path / DECISIONS_FILE, None)
        self._decisions = open(self.path / DECISIONS_FILE, "a" if append else "w",  # noqa: SIM115
                               encoding="utf-8")
        self._files[DECISIONS_FILE] = self._decisions
        self._shape: tuple[int, int] | None = None
        self._snapshots: dict[float, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
        self._snapshots_dirty = False
        self._last_snapshot: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
        self._last_flush = time.monotonic()
        self._last_snapshot_write = time.monotonic()
        self.rows_written: dict[str, int] = {name: 0 for name in TABLE_FILES}
        if append and (self.path / SNAPSHOTS_FILE).exists():
            self._resume_snapshots()

    def _resume_snapshots(self) -> None:
        data = _read_npz(self.path / SNAPSHOTS_FILE)
        times = np.asarray(data.get("times_s", []), float)
        for key, arr in data.items():
            kind, _, model = key.partition("/")
            if kind != "mean_c" or f"sd_c/{model}" not in data:
                continue
            sd = data[f"sd_c/{model}"]
            self._shape = tuple(arr.shape[1:])  # type: ignore[assignment]
            for k, t in enumerate(times):
                if np.isfinite(arr[k]).any():
                    pair = (arr[k].astype(np.float32), sd[k].astype(np.float32))
                    self._snapshots.setdefault(float(t), {})[model] = pair
                    self._last_snapshot[model] = (float(t), *pair)

    # -- context manager --------------------------------------------------------------------
    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- whole files ------------------------------------------------------------------------
    def write_config(self, text: str) -> None:
        """Store the resolved mission configuration (TOML text) as config.toml."""
        if not isinstance(text, str):
            raise TypeError(f"config text must be str, got {type(text).__name__}")
        _atomic_write_bytes(self.path / CONFIG_FILE, text.encode("utf-8"))

    def write_fields(
        self,
        grid: MissionGrid,
        prior_c: np.ndarray,
        truth_c: np.ndarray,
        truth_time_posix_s: float | None = None,
    ) -> None:
        """Store the grid (grid.json) and the prior and true temperature fields (fields.npz)."""
        prior = np.asarray(prior_c, float)
        truth = np.asarray(truth_c, float)
        for name, arr in (("prior_c", prior), ("truth_c", truth)):
            if arr.shape != grid.shape:
                raise ValueError(f"{name} has shape {arr.shape}, grid is {grid.shape}")
        prior = np.where(grid.land, np.nan, prior)
        truth = np.where(grid.land, np.nan, truth)
        arrays: dict[str, np.ndarray] = {"prior_c": prior, "truth_c": truth, "land": grid.land}
        if truth_time_posix_s is not None:
            arrays["truth_time_posix_s"] = np.asarray(float(truth_time_posix_s))
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        with self._lock:
            self._shape = grid.shape
            _atomic_write_bytes(self.path / GRID_FILE, _dumps(grid.to_dict(), indent=1).encode())
            _atomic_write_bytes(self.path / FIELDS_FILE, buf.getvalue())

    def write_summary(self, summary: Mapping[str, Any]) -> None:
        """Store the mission summary (summary.json); may be called again to replace it."""
        if not isinstance(summary, Mapping):
            raise TypeError(f"summary must be a mapping, got {type(summary).__name__}")
        text = _dumps(summary, indent=2, sort_keys=False) + "\n"
        _atomic_write_bytes(self.path / SUMMARY_FILE, text.encode("utf-8"))

    # -- rows -------------------------------------------------------------------------------
    def _row(self, name: str, row: list[Any]) -> None:
        with self._lock:
            if self._closed:
                raise RunFolderError(f"run writer for {self.path} is closed")
            self._writers[name].writerow(row)
            self.rows_written[name] += 1
            self._maybe_flush()

    def add_sample(
        self,
        time_s: float,
        vehicle: str,
        lat_deg: float,
        lon_deg: float,
        depth_m: float,
        east_m: float,
        north_m: float,
        ix: int,
        iy: int,
        value_c: float,
    ) -> None:
        """Append one raw sample to samples.csv."""
        self._row(SAMPLES_FILE, [
            float(time_s), str(vehicle), float(lat_deg), float(lon_deg), float(depth_m),
            float(east_m), float(north_m), int(ix), int(iy), float(value_c),
        ])

    def add_cell(
        self,
        time_s: float,
        vehicle: str,
        sample_id: str,
        ix: int,
        iy: int,
        value_c: float,
        noise_var_c2: float,
        n_samples: int,
    ) -> None:
        """Append one assimilated per-cell observation to cells.csv."""
        self._row(CELLS_FILE, [
            float(time_s), str(vehicle), str(sample_id), int(ix), int(iy), float(value_c),
            float(noise_var_c2), int(n_samples),
        ])

    def add_track(
        self,
        time_s: float,
        vehicle: str,
        lat_deg: float,
        lon_deg: float,
        east_m: float,
        north_m: float,
        depth_m: float,
    ) -> None:
        """Append one position fix to tracks.csv."""
        self._row(TRACKS_FILE, [
            float(time_s), str(vehicle), float(lat_deg), float(lon_deg), float(east_m),
            float(north_m), float(depth_m),
        ])

    def add_metrics(
        self,
        time_s: float,
        model: str,
        mae_c: float,
        rmse_c: float,
        mae_hotspot_c: float,
        mean_sd_c: float,
        cells_sampled: int,
        distance_m: float,
    ) -> None:
        """Append one metrics row for a model (a vehicle name or "combined")."""
        self._row(METRICS_FILE, [
            float(time_s), str(model), float(mae_c), float(rmse_c), float(mae_hotspot_c),
            float(mean_sd_c), int(cells_sampled), float(distance_m),
        ])

    def add_decision(self, decision: Mapping[str, Any]) -> None:
        """Append one planner decision (needs at least ``time_s`` and ``vehicle``)."""
        if not isinstance(decision, Mapping):
            raise TypeError(f"a decision must be a mapping, got {type(decision).__name__}")
        missing = [k for k in ("time_s", "vehicle") if k not in decision]
        if missing:
            raise ValueError(f"decision lacks {', '.join(missing)}: {dict(decision)!r}")
        line = _dumps(decision) + "\n"
        with self._lock:
            if self._closed:
                raise RunFolderError(f"run writer for {self.path} is closed")
            self._decisions.write(line)
            self._maybe_flush()

    def add_snapshot(
        self, time_s: float, model: str, mean_c: np.ndarray, sd_c: np.ndarray
    ) -> None:
        """Keep a GP snapshot (posterior mean and sd grids) of one model at one time."""
        mean = np.array(mean_c, np.float32)
        sd = np.array(sd_c, np.float32)
        if mean.ndim != 2 or mean.shape != sd.shape:
            raise ValueError(f"snapshot grids must be 2-D and alike, got {mean.shape}, {sd.shape}")
        if "/" in str(model):
            raise ValueError(f"model name {model!r} may not contain '/'")
        with self._lock:
            if self._closed:
                raise RunFolderError(f"run writer for {self.path} is closed")
            if self._shape is None:
                self._shape = mean.shape
            elif mean.shape != self._shape:
                raise ValueError(
                    f"snapshot has shape {mean.shape}, the run's grid is {self._shape}"
                )
            self._snapshots.setdefault(float(time_s), {})[str(model)] = (mean, sd)
            self._last_snapshot[str(model)] = (float(time_s), mean, sd)
            self._snapshots_dirty = True
            self._maybe_flush()

    def last_snapshot(self, model: str) -> tuple[float, np.ndarray, np.ndarray] | None:
        """The latest (time_s, mean_c, sd_c) given for a model, or None."""
        with self._lock:
            return self._last_snapshot.get(model)

    # -- flushing ---------------------------------------------------------------------------
    def _maybe_flush(self) -> None:
        now = time.monotonic()
        if now - self._last_flush >= self.flush_interval_s:
            self._flush_files()
        if self._snapshots_dirty and now - self._last_snapshot_write >= self.snapshot_interval_s:
            self._write_snapshots()

    def _flush_files(self) -> None:
        for fh in self._files.values():
            fh.flush()
        self._last_flush = time.monotonic()

    def _write_snapshots(self) -> None:
        times = sorted(self._snapshots)
        arrays: dict[str, np.ndarray] = {"times_s": np.asarray(times, float)}
        if times and self._shape is not None:
            models = sorted({m for per_time in self._snapshots.values() for m in per_time})
            for model in models:
                mean = np.full((len(times), *self._shape), np.nan, np.float32)
                sd = np.full_like(mean, np.nan)
                for k, t in enumerate(times):
                    if model in self._snapshots[t]:
                        mean[k], sd[k] = self._snapshots[t][model]
                arrays[f"mean_c/{model}"] = mean
                arrays[f"sd_c/{model}"] = sd
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        _atomic_write_bytes(self.path / SNAPSHOTS_FILE, buf.getvalue())
        self._snapshots_dirty = False
        self._last_snapshot_write = time.monotonic()

    def flush(self) -> None:
        """Push every buffered row to disk now (snapshots are written at close)."""
        with self._lock:
            if not self._closed:
                self._flush_files()

    def close(self) -> None:
        """Flush and close every file and write snapshots.npz; calling it twice is harmless."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            for fh in self._files.values():
                fh.close()
            self._write_snapshots()

    @property
    def closed(self) -> bool:
        return self._closed


def _prepare_append(path: Path, header: list[str] | None) -> bool:
    """Make a file ready for appending; True when it must be started afresh (with a header).

    A last line without its newline (a crash mid-write) is cut off; a CSV whose header differs
    from ``header`` is refused rather than mixed.
    """
    if not path.exists() or path.stat().st_size == 0:
        return True
    with open(path, "rb+") as fh:
        data = fh.read()
        if not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            fh.truncate(cut)
            data = data[:cut]
    if not data:
        return True
    if header is not None:
        first = next(csv.reader([data.split(b"\n", 1)[0].decode("utf-8")]))
        if first != header:
            raise RunFolderError(f"{path}: cannot append, its header {first} is not {header}")
    return False


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------
@dataclass
class Table:
    """Columns of one CSV file as numpy arrays of equal length (strings as ``str`` arrays)."""

    columns: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns are {list(self.columns)}") from None

    def __getattr__(self, name: str) -> np.ndarray:
        columns = self.__dict__.get("columns", {})
        if name in columns:
            return columns[name]
        raise AttributeError(name)

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    def __iter__(self) -> Iterator[str]:
        return iter(self.columns)

    def where(self, mask: np.ndarray) -> Table:
        """The rows where a boolean mask is true."""
        return Table({k: v[mask] for k, v in self.columns.items()})

    def select(self, column: str, value: str) -> Table:
        """The rows whose ``column`` equals ``value`` (e.g. one vehicle), in time order."""
        sub = self.where(self[column] == value)
        if "time_s" in sub.columns and len(sub):
            sub = sub.where(np.argsort(sub["time_s"], kind="stable"))
        return sub


@dataclass
class Snapshots:
    """GP snapshots: ``times_s`` (k,) and per model ``mean_c[model]``, ``sd_c[model]`` (k,nx,ny)."""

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


def _empty_table(columns: Mapping[str, str]) -> Table:
    dtypes = {"f": float, "i": int, "s": str}
    return Table({k: np.array([], dtypes[t]) for k, t in columns.items()})


def _read_table(path: Path, columns: Mapping[str, str]) -> Table:
    """Parse one run CSV file, dropping a last line cut short by a crash (with a warning)."""
    if not path.exists():
        return _empty_table(columns)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RunFolderError(f"{path}: cannot read ({exc})") from exc
    if not text:
        return _empty_table(columns)
    truncated = not text.endswith("\n")
    if truncated:
        cut = text.rfind("\n")
        warnings.warn(
            f"{path}: dropping an incomplete last line {text[cut + 1:][:60]!r}",
            RuntimeWarning,
            stacklevel=3,
        )
        text = text[: cut + 1] if cut >= 0 else ""
        if not text:
            return _empty_table(columns)
    rows = list(csv.reader(io.StringIO(text)))
    header = rows[0]
    missing = [c for c in columns if c not in header]
    if missing:
        raise RunFolderError(f"{path}: header lacks column(s) {', '.join(missing)}")
    width = len(header)
    body = rows[1:]
    if body and len(body[-1]) != width:
        warnings.warn(f"{path}: dropping a malformed last line", RuntimeWarning, stacklevel=3)
        body = body[:-1]
    for lineno, row in enumerate(body, start=2):
        if len(row) != width:
            raise RunFolderError(
                f"{path}: line {lineno} has {len(row)} fields, the header has {width}"
            )
    out: dict[str, np.ndarray] = {}
    for col, kind in columns.items():
        j = header.index(col)
        values = [row[j] for row in body]
        try:
            if kind == "f":
                out[col] = np.array(values, dtype=float) if values else np.array([], float)
            elif kind == "i":
                out[col] = np.array(values, dtype=np.int64) if values else np.array([], int)
            else:
                out[col] = np.array(values, dtype=str) if values else np.array([], str)
        except ValueError as exc:
            bad = next(i for i, v in enumerate(values) if not _parses(v, kind))
            raise RunFolderError(
                f"{path}: line {bad + 2}, column {col}: {values[bad]!r} is not "
                f"{'a number' if kind == 'f' else 'an integer'}"
            ) from exc
    return Table(out)


def _parses(value: str, kind: str) -> bool:
    try:
        (float if kind == "f" else int)(value)
    except ValueError:
        return False
    return True


def read_json_lines(path: Path, error: type[Exception] = ValueError) -> list[dict[str, Any]]:
    """The JSON objects of a JSON-lines file, in order.

    A last line cut short by a crash (no final newline) is dropped with a warning; any other bad
    line raises ``error`` naming the file and line.
    """
    try:
        lines = path.read_text(encoding="utf-8").split("\n")
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read ({exc})") from exc
    # A file written completely ends with "\n", so the final element is empty.
    tail = lines.pop()
    if tail.strip():
        warnings.warn(f"{path}: dropping an incomplete last line", RuntimeWarning, stacklevel=3)
    out = []
    for lineno, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise error(f"{path}: line {lineno} is not JSON ({exc.msg})") from exc
        if not isinstance(obj, dict):
            raise error(f"{path}: line {lineno} is not a JSON object")
        out.append(obj)
    return out


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    return read_json_lines(path, RunFolderError)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunFolderError(f"{path}: not readable JSON ({exc})") from exc


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except Exception as exc:  # zipfile, pickle and value errors all mean "corrupt"
        raise RunFolderError(f"{path}: not a readable .npz archive ({exc})") from exc


@dataclass
class RunFolder:
    """One run folder read back into memory (see the module docstring for the layout)."""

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

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> RunFolder:
        """Read a run folder; raises :class:`RunFolderError` naming the file at fault."""
        root = Path(path)
        if not root.exists():
            raise RunFolderError(f"run folder {root} does not exist")
        if not root.is_dir():
            raise RunFolderError(f"{root} is not a directory (a run folder is expected)")
        if not (root / GRID_FILE).exists():
            present = [n for n in RUN_FILES if (root / n).exists()]
            what = "is not a run folder" if not present else "is incomplete"
            raise RunFolderError(f"{root} {what}: {GRID_FILE} is missing")
        grid_dict = _read_json(root / GRID_FILE)
        try:
            grid = MissionGrid.from_dict(grid_dict)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise RunFolderError(f"{root / GRID_FILE}: not a mission grid ({exc})") from exc

        fields = _read_npz(root / FIELDS_FILE) if (root / FIELDS_FILE).exists() else {}
        nan_grid = np.full(grid.shape, np.nan)
        prior = np.asarray(fields.get("prior_c", nan_grid), float)
        truth = np.asarray(fields.get("truth_c", nan_grid), float)
        land = np.asarray(fields.get("land", grid.land), bool)
        for name, arr in (("prior_c", prior), ("truth_c", truth), ("land", land)):
            if arr.shape != grid.shape:
                raise RunFolderError(
                    f"{root / FIELDS_FILE}: {name} has shape {arr.shape}, grid is {grid.shape}"
                )
        if not np.array_equal(land, grid.land):
            grid = grid.with_land(land)
        tt = fields.get("truth_time_posix_s")
        truth_time = float(tt) if tt is not None else None

        config_path = root / CONFIG_FILE
        try:
            config_text = config_path.read_text(encoding="utf-8") if config_path.exists() else ""
        except (OSError, UnicodeDecodeError) as exc:
            raise RunFolderError(f"{config_path}: cannot read ({exc})") from exc
        summary_path = root / SUMMARY_FILE
        summary = _read_json(summary_path) if summary_path.exists() else {}
        if not isinstance(summary, dict):
            raise RunFolderError(f"{summary_path}: expected a JSON object")

        snapshots = Snapshots(np.array([], float))
        if (root / SNAPSHOTS_FILE).exists():
            data = _read_npz(root / SNAPSHOTS_FILE)
            times = np.asarray(data.get("times_s", np.array([], float)), float)
            snapshots = Snapshots(times)
            for key, arr in data.items():
                kind, _, model = key.partition("/")
                if kind not in ("mean_c", "sd_c") or not model:
                    continue
                if arr.shape != (len(times), *grid.shape):
                    raise RunFolderError(
                        f"{root / SNAPSHOTS_FILE}: {key} has shape {arr.shape}, expected "
                        f"{(len(times), *grid.shape)}"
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
            samples=_read_table(root / SAMPLES_FILE, SAMPLE_COLUMNS),
            cells=_read_table(root / CELLS_FILE, CELL_COLUMNS),
            tracks=_read_table(root / TRACKS_FILE, TRACK_COLUMNS),
            decisions=_read_jsonl(root / DECISIONS_FILE),
            metrics=_read_table(root / METRICS_FILE, METRIC_COLUMNS),
            snapshots=snapshots,
            summary=summary,
        )

    # -- derived views ----------------------------------------------------------------------
    @property
    def config(self) -> dict[str, Any]:
        """config.toml parsed; an empty dict (with a warning) if it is missing or not TOML."""
        if not self.config_text.strip():
            return {}
        try:
            return tomllib.loads(self.config_text)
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
