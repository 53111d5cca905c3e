"""Everything a vehicle records: to its run folder and, for an actor, first to its log.

The log (``agent-<vehicle>.log``, :class:`~auvsampler.runs.actor_log.SampleLog`) comes
first and is the one a resume reads; the run folder (the layout of
:mod:`auvsampler.runs.layout`) follows at once. On resume the run folder's tables are written
again from the log, so they hold every record even when the crash came between the two writes;
the GP snapshots already written are kept. Without a log (the fast simulator) only the run
folder is written, and waypoint and event records are not kept. Thread-safe.

Each sample carries the depth it was taken at and the grid's depth layer of that depth; cells
carry their own layer. In the log both say ``layer`` (a log written before it existed has none:
layer 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.agent import NOT_EVALUATED, ClosedCell
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation
from auvsampler.runs.actor_log import SampleLog
from auvsampler.runs.layout import SNAPSHOTS_FILE
from auvsampler.runs.writer import RunWriter


def read_snapshots(out_dir: Path) -> list[tuple[float, str, np.ndarray, np.ndarray]]:
    """The GP snapshots of a run folder as (time_s, model, mean_c, sd_c); [] if none/corrupt."""
    path = Path(out_dir) / SNAPSHOTS_FILE
    if not path.exists():
        return []
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception:  # a snapshot file cut short by a crash: the log still has the metrics
        return []
    times = np.asarray(arrays.get("times_s", []), float)
    out = []
    for key, mean in arrays.items():
        kind, _, model = key.partition("/")
        if kind != "mean_c" or f"sd_c/{model}" not in arrays:
            continue
        sd = arrays[f"sd_c/{model}"]
        for k, t in enumerate(times):
            if np.isfinite(mean[k]).any():
                out.append((float(t), model, mean[k], sd[k]))
    return out


class RunRecorder:
    """Writes run-folder rows (and log records, with a log) for one vehicle at ``depth_m``."""

    def __init__(self, writer: RunWriter | None, grid: MissionGrid, vehicle: str,
                 depth_m: float, log: SampleLog | None = None) -> None:
        self.log = log
        self.writer = writer
        self.grid = grid
        self.vehicle = vehicle
        self.depth_m = float(depth_m)
        self.layer = grid.layer_of_depth(self.depth_m)

    def bind(self, writer: RunWriter) -> None:
        """Write the run-folder rows into ``writer`` from now on. Late by necessity: the fast
        simulator builds its recorders with the mission runner, and makes the run folder only
        once that has succeeded (a mission that cannot be set up leaves no folder)."""
        self.writer = writer

    # -- live records -----------------------------------------------------------------------
    def samples(self, times_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray,
                values_c: np.ndarray, depth_m: np.ndarray | None = None,
                layers: np.ndarray | None = None, qc_flags: np.ndarray | None = None
                ) -> None:
        """Samples as the log and samples.csv keep them (times and positions to the mm), each
        at its depth (m) and layer (default: the vehicle's ``depth_m`` and its layer), with its
        QARTOD flag (default 2, not evaluated)."""
        to_folder = self.writer is not None and self.writer.raw_samples
        if self.log is None and not to_folder:
            return
        shape = np.shape(times_s)
        depths = np.broadcast_to(np.asarray(self.depth_m if depth_m is None else depth_m,
                                            float), shape)
        layer_of = np.broadcast_to(np.asarray(self.layer if layers is None else layers, int),
                                   shape)
        east, north = self.grid.latlon_to_east_north_m(lat_deg, lon_deg)
        ix, iy = self.grid.cell_of_east_north(east, north)
        inside = (ix >= 0) & (ix < self.grid.nx) & (iy >= 0) & (iy < self.grid.ny)
        times = np.round(np.asarray(times_s, float), 3)
        lat, lon = np.asarray(lat_deg, float), np.asarray(lon_deg, float)
        east_m, north_m = np.round(east, 3), np.round(north, 3)
        ix, iy = np.where(inside, ix, -1), np.where(inside, iy, -1)
        values = np.asarray(values_c, float)
        qc = np.broadcast_to(np.asarray(NOT_EVALUATED if qc_flags is None else qc_flags, int),
                             shape)
        if self.log is not None and not self.log.closed:
            self._write([
                {"k": "sample", "t": t, "lat_deg": la, "lon_deg": lo, "depth_m": d,
                 "east_m": e, "north_m": n, "ix": i, "iy": j, "layer": k,
                 "value_c": v if math.isfinite(v) else None, "qc": q}
                for t, la, lo, e, n, i, j, v, d, k, q in zip(
                    times.tolist(), lat.tolist(), lon.tolist(), east_m.tolist(),
                    north_m.tolist(), ix.tolist(), iy.tolist(), values.tolist(),
                    depths.tolist(), layer_of.tolist(), qc.tolist(), strict=True)])
        if to_folder and self.writer is not None and not self.writer.closed:
            # the rows as the log holds them (a value that is not finite: nan), column by column
            self.writer.add_sample_columns([
                times, [self.vehicle] * len(times), lat, lon, depths, east_m, north_m, ix, iy,
                layer_of, np.where(np.isfinite(values), values, math.nan), qc])

    def own_cell(self, closed: ClosedCell) -> None:
        o = closed.observation
        rec = {"k": "cell", "t": o.time_s, "id": o.sample_id, "ix": o.cell[0], "iy": o.cell[1],
               "layer": o.layer, "value_c": o.value_c, "noise_var_c2": o.noise_var_c2,
               "n": closed.n_samples}
        self._write([rec])
        self._cell_row(rec, self.vehicle)

    def peer_cells(self, observations: Sequence[Observation], received_s: float,
                   via: str | None = None) -> None:
        """Cells of other vehicles that arrived at ``received_s`` from peer ``via`` (None:
        from their sources)."""
        recs: list[dict[str, Any]] = [
            {"k": "peer_cell", "t": o.time_s, "recv_t": round(received_s, 3),
             "id": o.sample_id, "source": o.source, "via": o.source if via is None else via,
             "ix": o.cell[0], "iy": o.cell[1], "layer": o.layer, "value_c": o.value_c,
             "noise_var_c2": o.noise_var_c2, **({"n": o.n_samples} if o.n_samples else {})}
            for o in observations]
        self._write(recs)
        for r in recs:
            self._cell_row(r, r["source"])

    def decision(self, record: dict[str, Any]) -> None:
        self._write([{"k": "decision", "t": record.get("time_s"), "record": record}])
        if self.writer is not None and not self.writer.closed:
            self.writer.add_decision(record)

    def track(self, time_s: float, lat_deg: float, lon_deg: float, distance_m: float,
              jumped: bool = False, depth_m: float | None = None,
              east_north_m: tuple[float, float] | None = None) -> None:
        """A track point at the vehicle's depth then (default: its mission depth);
        ``east_north_m``: the point on the grid, when the caller has converted it already."""
        east, north = self.grid.latlon_to_east_north_m(lat_deg, lon_deg) \
            if east_north_m is None else east_north_m
        rec = {"k": "track", "t": round(float(time_s), 3), "lat_deg": float(lat_deg),
               "lon_deg": float(lon_deg), "east_m": round(float(east), 3),
               "north_m": round(float(north), 3), "distance_m": round(float(distance_m), 3),
               "depth_m": round(float(self.depth_m if depth_m is None else depth_m), 3)}
        if jumped:
            rec["jumped"] = True
        self._write([rec])
        self._track_row(rec)

    def metrics(self, row: dict[str, Any], snapshot: tuple[np.ndarray, np.ndarray] | None
                ) -> None:
        self._write([{"k": "metrics", "t": row["time_s"], "row": row,
                      "snapshot": snapshot is not None}])
        if self.writer is None or self.writer.closed:
            return
        self.writer.add_metrics(**row)
        if snapshot is not None:
            self.writer.add_snapshot(row["time_s"], row["model"], *snapshot)

    def waypoint(self, event: str, cell: tuple[int, int], time_s: float, **info: Any) -> None:
        self._write([{"k": "waypoint", "t": round(float(time_s), 3), "event": event,
                      "cell": list(cell), **info}])

    def event(self, time_s: float | None, what: str, **info: Any) -> None:
        self._write([{"k": "event", "t": time_s, "what": what, **info}])

    def given(self, kind: str, time_s: float, **info: Any) -> None:
        """A log-only record of something the decision core was given that no run-folder table
        holds (a plan-ahead call, a peer's state), so a log can be fed to a core again."""
        if self.log is not None:
            self._write([{"k": kind, "t": float(time_s), **info}])

    def _write(self, records: list[dict[str, Any]]) -> None:
        if self.log is not None and not self.log.closed:
            self.log.write_many(records)

    # -- run folder rows --------------------------------------------------------------------
    def _sample_row(self, r: dict[str, Any]) -> None:
        if self.writer is None or self.writer.closed:  # after the end nothing more is written
            return
        value = r["value_c"]
        self.writer.add_sample(r["t"], self.vehicle, r["lat_deg"], r["lon_deg"], r["depth_m"],
                               r["east_m"], r["north_m"], r["ix"], r["iy"],
                               math.nan if value is None else value, int(r.get("layer", 0)),
                               int(r.get("qc", NOT_EVALUATED)))

    def _cell_row(self, r: dict[str, Any], who: str) -> None:
        if self.writer is None or self.writer.closed:
            return
        self.writer.add_cell(r["t"], who, r["id"], r["ix"], r["iy"], r["value_c"],
                             r["noise_var_c2"], int(r.get("n", 0)), int(r.get("layer", 0)),
                             holder=self.vehicle, via=r.get("via", who),
                             received_s=r.get("recv_t", r["t"]))

    def _track_row(self, r: dict[str, Any]) -> None:
        if self.writer is None or self.writer.closed:
            return
        self.writer.add_track(r["t"], self.vehicle, r["lat_deg"], r["lon_deg"], r["east_m"],
                              r["north_m"], r.get("depth_m", self.depth_m))

    def replay(self, records: Sequence[dict[str, Any]],
               snapshots: Sequence[tuple[float, str, np.ndarray, np.ndarray]]) -> None:
        """Write the run-folder rows of logged records (on resume, into a fresh writer)."""
        assert self.writer is not None, "replay writes into a run folder"
        seen: set[str] = set()
        for r in records:
            kind = r["k"]
            if kind == "sample":
                self._sample_row(r)
            elif kind in ("cell", "peer_cell"):
                if r["id"] not in seen:
                    seen.add(r["id"])
                    self._cell_row(r, self.vehicle if kind == "cell" else r["source"])
            elif kind == "track":
                self._track_row(r)
            elif kind == "decision":
                self.writer.add_decision(r["record"])
            elif kind == "metrics":
                self.writer.add_metrics(**r["row"])
        for t, model, mean, sd in snapshots:
            self.writer.add_snapshot(t, model, mean, sd)
