"""The actor's durable log: one JSON object per line, appended as things happen.

Every record is written and flushed to the operating system at once (a crash of the process
loses nothing written), and a background thread fsyncs the file at most every
``fsync_interval_s`` (a crash of the machine loses at most that much); a writer never waits for
the disk's fsync. A reader drops a last
line cut short by a crash; any other bad line is an error naming the line.

Each record has ``k`` (its kind) and ``t`` (mission seconds) where a time applies. Kinds the
actor writes: ``mission`` (first record: vehicle, system, mission_start_posix_s, duration_s and
``version``, the log's format: :data:`LOG_FORMAT_VERSION`; a reader refuses a newer one),
``resume``, ``sample``, ``cell`` (own per-cell observation), ``peer_cell``, ``decision``,
``waypoint``, ``track``, ``metrics``, ``event``, ``status`` and ``end``.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from auvsampler.runs.files import read_json_lines
from auvsampler.runs.layout import checked_format_version, json_ready

LOG_FORMAT_VERSION = 1
"""The version of the record kinds and fields above (the ``mission`` record's ``version``)."""


class SampleLogError(ValueError):
    """A log that cannot be read (names the file and line)."""


class SampleLog:
    """Append-only JSON-lines log; thread-safe. ``append=True`` continues an existing log."""

    def __init__(self, path: str | os.PathLike[str], *, append: bool = False,
                 fsync_interval_s: float = 0.5) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if append and self.path.exists():
            _cut_partial_line(self.path)
        elif not append and self.path.exists() and self.path.stat().st_size > 0:
            raise SampleLogError(f"log {self.path} exists; resume it or choose another folder")
        self._fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()
        self._sync_fd = os.dup(self._fh.fileno())
        """fsync goes through its own descriptor, so a slow disk never holds up a writer."""
        self._lock = threading.Lock()
        self._dirty = threading.Event()
        self._synced = threading.Event()
        self._closed = False
        self.fsync_interval_s = float(fsync_interval_s)
        self._syncer = threading.Thread(target=self._sync_loop, name=f"fsync-{self.path.name}",
                                        daemon=True)
        self._syncer.start()

    @property
    def closed(self) -> bool:
        return self._closed

    def write(self, kind: str, **fields: Any) -> None:
        """Append one record ``{"k": kind, **fields}``; ignored once the log is closed."""
        self.write_many([{"k": kind, **fields}])

    def write_many(self, records: Iterable[Mapping[str, Any]]) -> None:
        """Append records as one batch (one write, one flush)."""
        text = "".join(json.dumps(json_ready(r), allow_nan=False, separators=(",", ":")) + "\n"
                       for r in records)
        if not text:
            return
        with self._lock:
            if self._closed:
                return
            self._fh.write(text)
            self._fh.flush()
        self._dirty.set()

    def _sync_loop(self) -> None:
        try:
            while True:
                self._dirty.wait()
                self._dirty.clear()
                with contextlib.suppress(OSError):
                    os.fsync(self._sync_fd)
                if self._closed:
                    return
                time.sleep(self.fsync_interval_s)
        finally:
            os.close(self._sync_fd)
            self._synced.set()

    def close(self, wait_s: float = 5.0) -> None:
        """Flush and close; the last fsync is awaited up to ``wait_s`` seconds (0: not at all,
        as after a crash). Later writes are dropped."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            with contextlib.suppress(OSError):
                self._fh.flush()
            self._fh.close()
        self._dirty.set()
        if wait_s > 0:
            self._synced.wait(wait_s)

    def __enter__(self) -> SampleLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _cut_partial_line(path: Path) -> None:
    with open(path, "rb+") as fh:
        data = fh.read()
        if data and not data.endswith(b"\n"):
            fh.truncate(data.rfind(b"\n") + 1)


def read_log(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Every record of a log, in order (a last line cut short by a crash is dropped)."""
    p = Path(path)
    if not p.exists():
        raise SampleLogError(f"no log at {p}")
    records = read_json_lines(p, SampleLogError)
    for lineno, rec in enumerate(records, start=1):
        if not isinstance(rec.get("k"), str):
            raise SampleLogError(f"{p}: record {lineno} is not a log record (no 'k')")
        if rec["k"] == "mission":
            checked_format_version(rec.get("version"), LOG_FORMAT_VERSION, f"{p} line {lineno}",
                                   SampleLogError)
    return records
