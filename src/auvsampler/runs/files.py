"""The files of a run folder read back: CSV tables as numpy columns, JSON-lines logs, JSON
documents and ``.npz`` archives; a bad file raises an error naming it."""

from __future__ import annotations

import csv
import io
import json
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.runs.layout import RunFolderError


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


_DTYPES: dict[str, type] = {"f": float, "i": int, "s": str}


def _empty_table(columns: Mapping[str, str]) -> Table:
    return Table({k: np.array([], _DTYPES[t]) for k, t in columns.items()})


def column_array(kind: str, values: Sequence[Any] | np.ndarray) -> np.ndarray:
    """Python values of one column as :func:`read_table` reads their text (``kind``: ``f``,
    ``i`` or ``s``; a float's text reads back as the same float)."""
    if not len(values):
        return np.array([], _DTYPES[kind])
    return np.array(values, dtype=np.int64 if kind == "i" else _DTYPES[kind])


def read_table(path: Path, columns: Mapping[str, str],
               defaults: Mapping[str, Any] | None = None) -> Table:
    """Parse one run CSV file, dropping a last line cut short by a crash (with a warning).

    A column of ``defaults`` the header lacks (a file written before it existed) reads as its
    default value in every row; any other missing column is an error.
    """
    defaults = defaults or {}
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
    missing = [c for c in columns if c not in header and c not in defaults]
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
        if col not in header:
            out[col] = np.full(len(body), defaults[col], dtype=_DTYPES[kind])
            continue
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


def read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunFolderError(f"{path}: not readable JSON ({exc})") from exc


def read_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except Exception as exc:  # zipfile, pickle and value errors all mean "corrupt"
        raise RunFolderError(f"{path}: not a readable .npz archive ({exc})") from exc
