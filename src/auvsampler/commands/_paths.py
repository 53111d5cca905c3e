"""Checks of the files and folders a command is given, made before anything is written.

Each raises :class:`UsageError` with one line naming the option and what it accepts.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from auvsampler.child_call import call_apart
from auvsampler.commands._errors import UsageError


def _label(option: str, path: str | os.PathLike[str]) -> str:
    return f"{option} {path}" if option else str(path)


def _nearest_existing(p: Path) -> Path:
    p = p.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_writable_location(p: Path, label: str) -> None:
    """The nearest existing folder above ``p`` (or ``p`` itself, when it is an existing folder)
    must be a folder we may write in."""
    base = p.absolute() if p.is_dir() else _nearest_existing(p.parent)
    if not base.is_dir():
        raise UsageError(f"{label}: {base} is a file, so nothing can be written under it")
    if not os.access(base, os.W_OK | os.X_OK):
        raise UsageError(f"{label}: cannot write in {base} (permission denied)")


def input_file(path: str | os.PathLike[str], option: str, what: str = "a file") -> Path:
    """An existing, readable regular file."""
    p = Path(path).expanduser()
    label = _label(option, path)
    if not p.exists():
        raise UsageError(f"{label} does not exist; give {what}")
    if p.is_dir():
        raise UsageError(f"{label} is a folder; give {what}")
    if not os.access(p, os.R_OK):
        raise UsageError(f"{label}: cannot read it (permission denied)")
    return p


def input_dir(path: str | os.PathLike[str], option: str, what: str = "a run folder") -> Path:
    """An existing folder."""
    p = Path(path).expanduser()
    label = _label(option, path)
    if not p.exists():
        raise UsageError(f"{label} does not exist; give {what}")
    if not p.is_dir():
        raise UsageError(f"{label} is a file, not a folder; give {what}")
    return p


def output_file(path: str | os.PathLike[str], option: str, example: str,
                suffixes: Iterable[str] | None = None) -> Path:
    """A file that may be (over)written: not a folder, under a writable folder, with one of
    ``suffixes`` (lower case, with the dot) when given."""
    p = Path(path).expanduser()
    label = _label(option, path)
    if p.is_dir():
        raise UsageError(f"{label} is a folder; give a file name, e.g. {p / example}")
    if suffixes is not None:
        allowed = sorted(set(suffixes))
        if p.suffix.lower() not in allowed:
            raise UsageError(f"{label}: unsupported file type {p.suffix or '(none)'!r}; use one "
                             f"of {', '.join(allowed)}")
    _check_writable_location(p, label)
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(f"{label}: cannot overwrite it (permission denied)")
    return p


def output_dir(path: str | os.PathLike[str], option: str) -> Path:
    """A folder that exists or can be created."""
    p = Path(path).expanduser()
    label = _label(option, path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{label} is a file; give a folder (it is created if missing)")
    _check_writable_location(p, label)
    return p


def _open_and_close(path: Path) -> None:
    from oceanserver import open_field

    open_field(path).close()


def data_file(path: str | os.PathLike[str], option: str = "--data", *,
              apart: bool = False) -> Path:
    """An ocean-model netCDF file (SINMOD or CF z-level layout) that opens; with ``apart`` it
    is opened in a child process (:mod:`auvsampler.child_call`: no netCDF library loads here)."""
    from oceanserver import FieldFormatError

    p = input_file(path, option, "a SINMOD or CF z-level netCDF file")
    try:
        if apart:
            call_apart(_open_and_close, p, what=f"opening {p}")
        else:
            _open_and_close(p)
    except (FieldFormatError, OSError) as exc:
        reason = str(exc).removeprefix(f"{p}: ").removeprefix(f"{p.resolve()}: ")
        raise UsageError(f"{_label(option, path)}: {reason}; give a SINMOD or CF z-level "
                         "netCDF file") from None
    return p
