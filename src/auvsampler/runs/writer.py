"""Writes a run folder while the mission runs (the layout: :mod:`auvsampler.runs.layout`)."""

from __future__ import annotations

import csv
import io
import math
import os
import threading
import time
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.grid import MissionGrid
from auvsampler.runs.files import Table, column_array, read_npz
from auvsampler.runs.layout import (
    CELLS_FILE,
    CONFIG_FILE,
    DECISIONS_FILE,
    FIELDS_FILE,
    GRID_FILE,
    METRIC_COLUMNS,
    METRICS_FILE,
    RUN_FILES,
    RUN_FORMAT_VERSION,
    SAMPLE_COLUMNS,
    SAMPLES_FILE,
    SNAPSHOTS_FILE,
    SUMMARY_FILE,
    TABLE_FILES,
    TRACKS_FILE,
    RunFolderError,
    _atomic_write_bytes,
    _dumps,
    layer_metric_columns,
)


class RunWriter:
    """Writes one run folder while a mission runs. Thread-safe; use as a context manager.

    ``overwrite=False`` refuses a folder that already holds files; ``overwrite=True`` removes
    the run files listed in this module's layout (and nothing else) before writing.
    ``append=True`` resumes a folder left by an earlier (perhaps crashed) writer of the same
    mission: rows are added after the existing ones (a last line cut short is removed first) and
    the existing snapshots are kept. ``raw_samples=False`` writes no samples.csv (its rows are
    taken and dropped): a folder of a sweep's many runs, whose figures come from the other
    tables.
    """

    def __init__(
        self,
        out_dir: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        append: bool = False,
        flush_interval_s: float = 2.0,
        snapshot_interval_s: float = 60.0,
        keep_samples: bool = False,
        raw_samples: bool = True,
    ) -> None:
        if overwrite and append:
            raise ValueError("choose overwrite or append, not both")
        if append and not raw_samples:
            raise ValueError("a resumed folder keeps its raw samples")
        self.raw_samples = bool(raw_samples)
        """Whether samples.csv is written."""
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
        self._metric_layers: list[str] = []
        tables = {name: columns for name, columns in TABLE_FILES.items()
                  if raw_samples or name != SAMPLES_FILE}
        for name, columns in tables.items():
            found = _prepare_append(self.path / name, list(columns)) if append else None
            fresh = found is None
            if found and name == METRICS_FILE:
                self._metric_layers = found[len(columns):]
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
        self._shape: tuple[int, ...] | None = None
        self._snapshots: dict[float, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
        self._snapshots_dirty = False
        self._last_snapshot: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
        self._last_flush = time.monotonic()
        self._last_snapshot_write = time.monotonic()
        self.rows_written: dict[str, int] = {name: 0 for name in TABLE_FILES}
        self._kept_samples: list[list[np.ndarray]] | None = (
            [[] for _ in SAMPLE_COLUMNS] if keep_samples and raw_samples and not append
            else None)
        """samples.csv's rows kept in memory, column by column (``keep_samples``, while every
        row came through :meth:`add_sample_columns`)."""
        if append and (self.path / SNAPSHOTS_FILE).exists():
            self._resume_snapshots()

    def _resume_snapshots(self) -> None:
        data = read_npz(self.path / SNAPSHOTS_FILE)
        times = np.asarray(data.get("times_s", []), float)
        for key, arr in data.items():
            kind, _, model = key.partition("/")
            if kind != "mean_c" or f"sd_c/{model}" not in data:
                continue
            sd = data[f"sd_c/{model}"]
            self._shape = tuple(arr.shape[1:])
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
        """Store the grid (grid.json) and the prior and true temperature fields (fields.npz):
        ``(nx, ny)`` maps (of the first layer), or ``(n_layers, nx, ny)`` volumes on a grid of
        several layers (with the layers' land masks; metrics.csv then gets its per-layer
        columns)."""
        prior = np.asarray(prior_c, float)
        truth = np.asarray(truth_c, float)
        volume = prior.ndim == 3 and grid.n_layers > 1
        shape = grid.volume_shape if volume else grid.shape
        land = grid.layer_land if volume else grid.land
        for name, arr in (("prior_c", prior), ("truth_c", truth)):
            if arr.shape != shape:
                raise ValueError(f"{name} has shape {arr.shape}, grid is {shape}")
        prior = np.where(land, np.nan, prior)
        truth = np.where(land, np.nan, truth)
        arrays: dict[str, np.ndarray] = {"prior_c": prior, "truth_c": truth, "land": grid.land}
        if volume:
            arrays["layer_land"] = grid.layer_land
            arrays["depths_m"] = np.asarray(grid.depths_m, float)
        if truth_time_posix_s is not None:
            arrays["truth_time_posix_s"] = np.asarray(float(truth_time_posix_s))
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # (stub: allow_pickle)
        with self._lock:
            self._set_metric_layers(layer_metric_columns(grid.n_layers if volume else 1))
            self._shape = shape
            grid_doc = {"format_version": RUN_FORMAT_VERSION, **grid.to_dict()}
            _atomic_write_bytes(self.path / GRID_FILE, _dumps(grid_doc, indent=1).encode())
            _atomic_write_bytes(self.path / FIELDS_FILE, buf.getvalue())

    def _set_metric_layers(self, layers: list[str]) -> None:
        """Give metrics.csv the per-layer columns of the grid while it holds no row yet."""
        if layers == self._metric_layers:
            return
        fh = self._files[METRICS_FILE]
        fh.flush()
        header = list(METRIC_COLUMNS) + self._metric_layers
        if fh.tell() != len(",".join(header)) + 1:
            raise RunFolderError(f"{self.path / METRICS_FILE} holds rows with the columns "
                                 f"{header}; the grid's layers need {layers} after them")
        fh.seek(0)
        fh.truncate()
        self._writers[METRICS_FILE].writerow(list(METRIC_COLUMNS) + layers)
        self._metric_layers = list(layers)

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
        layer: int = 0,
        qc_flag: int = 2,
    ) -> None:
        """Append one raw sample (of depth ``layer``, with its QARTOD flag) to samples.csv."""
        self._kept_samples = None
        if not self.raw_samples:
            return
        self._row(SAMPLES_FILE, [
            float(time_s), str(vehicle), float(lat_deg), float(lon_deg), float(depth_m),
            float(east_m), float(north_m), int(ix), int(iy), int(layer), float(value_c),
            int(qc_flag),
        ])

    def kept_samples(self) -> Table | None:
        """samples.csv as :meth:`RunFolder.load` reads it, from the rows kept in memory (None:
        not kept, or not every row was)."""
        with self._lock:
            if self._kept_samples is None:
                return None
            return Table({col: np.concatenate(chunks) if chunks else column_array(kind, [])
                          for (col, kind), chunks in zip(SAMPLE_COLUMNS.items(),
                                                         self._kept_samples, strict=True)})

    def add_samples(self, rows: list[tuple[float, str, float, float, float, float, float, int,
                                           int, int, float, int]]) -> None:
        """Append raw samples to samples.csv at once, each ``(time_s, vehicle, lat_deg,
        lon_deg, depth_m, east_m, north_m, ix, iy, layer, value_c, qc_flag)`` (as
        :meth:`add_sample` takes them, but the layer before the value, its column order)."""
        table = [[float(t), str(v), float(la), float(lo), float(d), float(e), float(n), int(i),
                  int(j), int(k), float(c), int(q)] for t, v, la, lo, d, e, n, i, j, k, c, q
                 in rows]
        self._kept_samples = None
        if not self.raw_samples:
            return
        with self._lock:
            if self._closed:
                raise RunFolderError(f"run writer for {self.path} is closed")
            self._writers[SAMPLES_FILE].writerows(table)
            self.rows_written[SAMPLES_FILE] += len(table)
            self._maybe_flush()

    def add_sample_columns(self, columns: Sequence[Sequence[Any] | np.ndarray]) -> None:
        """Append raw samples to samples.csv given as its twelve columns (numpy arrays or lists
        of equal length, in the column order of :meth:`add_samples`: floats, ints and
        strings): the same rows, formatted a column at a time."""
        if len(columns) != len(SAMPLE_COLUMNS) or len({len(c) for c in columns}) > 1:
            raise ValueError(f"expected {len(SAMPLE_COLUMNS)} sample columns of one length, got "
                             f"lengths {[len(c) for c in columns]}")
        if not self.raw_samples:
            return
        kept = [column_array(kind, column) for kind, column in zip(SAMPLE_COLUMNS.values(),
                                                                   columns, strict=True)]
        text = csv_rows_text(kept)
        with self._lock:
            if self._closed:
                raise RunFolderError(f"run writer for {self.path} is closed")
            if text is None:
                self._writers[SAMPLES_FILE].writerows(zip(*(k.tolist() for k in kept),
                                                          strict=True))
            else:
                self._files[SAMPLES_FILE].write(text)
            self.rows_written[SAMPLES_FILE] += len(kept[0])
            if self._kept_samples is not None:
                for chunks, column in zip(self._kept_samples, kept, strict=True):
                    chunks.append(column)
            self._maybe_flush()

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
        layer: int = 0,
        holder: str | None = None,
        via: str | None = None,
        received_s: float | None = None,
    ) -> None:
        """Append one assimilated per-cell observation (of depth ``layer``) to cells.csv: the
        map of ``holder`` (default: ``vehicle``, who measured it) took it from ``via`` (default:
        ``vehicle``) at ``received_s`` (default: ``time_s``)."""
        self._row(CELLS_FILE, [
            float(time_s), str(vehicle), str(sample_id), int(ix), int(iy), int(layer),
            float(value_c), float(noise_var_c2), int(n_samples),
            str(vehicle if holder is None else holder), str(vehicle if via is None else via),
            float(time_s if received_s is None else received_s),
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
        mae_front_c: float = math.nan,
        front_position_m: float = math.nan,
        excursion_error: float = math.nan,
        **layer_mae_c: float,
    ) -> None:
        """Append one metrics row for a model (a vehicle name or "combined"); the feature
        metrics are NaN when not given; a grid of several layers also takes each layer's MAE,
        ``mae_c_layer0=...`` and so on."""
        if sorted(layer_mae_c) != sorted(self._metric_layers):
            raise ValueError(f"metrics row has the layer columns {sorted(layer_mae_c)}, the "
                             f"run's grid {self._metric_layers}")
        self._row(METRICS_FILE, [
            float(time_s), str(model), float(mae_c), float(rmse_c), float(mae_hotspot_c),
            float(mean_sd_c), int(cells_sampled), float(distance_m), float(mae_front_c),
            float(front_position_m), float(excursion_error),
            *(float(layer_mae_c[c]) for c in self._metric_layers),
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
        """Keep a GP snapshot (posterior mean and sd maps, or volumes) of one model at one
        time."""
        mean = np.array(mean_c, np.float32)
        sd = np.array(sd_c, np.float32)
        if mean.ndim not in (2, 3) or mean.shape != sd.shape:
            raise ValueError(f"snapshot grids must be 2-D maps or 3-D volumes and alike, got "
                             f"{mean.shape}, {sd.shape}")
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
        """Write snapshots.npz (as ``np.savez_compressed`` lays it out), one array at a time
        straight to the file: no second copy of every snapshot, nor of the compressed file,
        is held at once (hundreds of MB on a large grid)."""
        times = sorted(self._snapshots)
        path = self.path / SNAPSHOTS_FILE
        tmp = path.with_name(path.name + ".tmp")
        # deflate level 1: float32 maps compress about as well as at the default level 6
        # (5.38 vs 5.38 MB on 100 x 100 cells) in half the time
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True,
                             compresslevel=1) as zf:
            _zip_array(zf, "times_s", np.asarray(times, float))
            if times and self._shape is not None:
                models = sorted({m for per_time in self._snapshots.values() for m in per_time})
                for model in models:
                    for kind, part in (("mean_c", 0), ("sd_c", 1)):
                        arr = np.full((len(times), *self._shape), np.nan, np.float32)
                        for k, t in enumerate(times):
                            if model in self._snapshots[t]:
                                arr[k] = self._snapshots[t][model][part]
                        _zip_array(zf, f"{kind}/{model}", arr)
                        del arr
        os.replace(tmp, path)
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


def csv_rows_text(columns: Sequence[np.ndarray]) -> str | None:
    """The lines ``csv.writer(lineterminator="\\n").writerows`` writes for these columns
    (float, int or str arrays of one length), built a column at a time: a float's text is its
    ``repr``, a column of one value is formatted once. None when a string would need quoting
    (the caller then writes through the csv module)."""
    n = len(columns[0]) if columns else 0
    if n == 0:
        return ""
    parts: list[str] = []
    varying: list[list[str]] = []
    for col in columns:
        first = col[0]
        if col.dtype.kind in "US":
            values = col.tolist()
            if any(_needs_quoting(v) for v in set(values)):
                return None
            if values.count(values[0]) == n:
                parts.append(values[0].replace("%", "%%"))
                continue
            varying.append(values)
        elif col.dtype.kind == "f":
            # one value (not a zero, whose sign the comparison ignores, nor a NaN)
            if first != 0.0 and bool((col == first).all()):
                parts.append(repr(float(first)))
                continue
            varying.append(list(map(repr, col.tolist())))
        else:
            if bool((col == first).all()):
                parts.append(str(int(first)))
                continue
            varying.append(list(map(str, col.tolist())))
        parts.append("%s")
    line = ",".join(parts) + "\n"
    if not varying:
        return line.replace("%%", "%") * n
    return "".join([line % row for row in zip(*varying, strict=True)])


def _needs_quoting(text: str) -> bool:
    """Whether the csv module's minimal quoting would quote this field."""
    return not text or any(c in text for c in ',"\r\n') or text != text.strip()


def _zip_array(zf: zipfile.ZipFile, name: str, arr: np.ndarray) -> None:
    """One array of an ``.npz`` file, as numpy's ``savez`` writes it."""
    with zf.open(name + ".npy", "w", force_zip64=True) as fh:
        np.lib.format.write_array(fh, arr, allow_pickle=False)


def _prepare_append(path: Path, header: list[str] | None) -> list[str] | None:
    """Make a file ready for appending: the CSV header it holds (``[]`` for another file), or
    None when it must be started afresh (with a header).

    A last line without its newline (a crash mid-write) is cut off; a CSV whose header differs
    from ``header`` (metrics.csv: but for its per-layer columns) is refused rather than mixed.
    """
    if not path.exists() or path.stat().st_size == 0:
        return None
    with open(path, "rb+") as fh:
        data = fh.read()
        if not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            fh.truncate(cut)
            data = data[:cut]
    if not data:
        return None
    if header is None:
        return []
    first = next(csv.reader([data.split(b"\n", 1)[0].decode("utf-8")]))
    layers = first[len(header):]
    if first[:len(header)] != header or (
            layers and (header != list(METRIC_COLUMNS)
                        or layers != layer_metric_columns(len(layers)))):
        raise RunFolderError(f"{path}: cannot append, its header {first} is not {header}")
    return first
