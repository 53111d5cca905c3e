"""IMC log folders in DUNE's layout, the way Neptus's mission review (MRA) opens them.

An actor's log folder (``imc-VEHICLE/`` in its run folder) holds::

    Data.lsf      the IMC traffic, written and flushed while the mission runs
    Data.lsf.gz   the same, gzipped when the actor closes (Data.lsf is then removed)
    IMC.xml.gz    the IMC specification the messages were serialised with

A folder whose actor was killed keeps a plain Data.lsf; it reads as it is
(:func:`~auvsampler.imc.lsf.read_lsf`) and :func:`compress_leftover` completes it.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import imcpy

from auvsampler.imc.imc_spec import ImcSpec, ImcSpecError, load_imc_xml
from auvsampler.imc.lsf import DATA_LSF, compress_lsf, lsf_in_use, write_gzip

LOG_FOLDER_PREFIX = "imc-"
DATA_LSF_GZ = DATA_LSF + ".gz"
IMC_XML_GZ = "IMC.xml.gz"


class LogFolderBusy(RuntimeError):
    """A log folder's Data.lsf is open in a running writer."""


def is_log_folder(path: Path) -> bool:
    """Whether ``path`` is a folder holding Data.lsf or Data.lsf.gz."""
    return path.is_dir() and any((path / n).is_file() for n in (DATA_LSF, DATA_LSF_GZ))


def run_log_folders(run_dir: Path) -> list[Path]:
    """The log folders of a run folder (``imc-*``), or ``[run_dir]`` if it is one itself."""
    if run_dir.name.startswith(LOG_FOLDER_PREFIX) and is_log_folder(run_dir):
        return [run_dir]
    return sorted(p for p in run_dir.glob(f"{LOG_FOLDER_PREFIX}*") if is_log_folder(p))


def compress_leftover(folder: Path) -> int | None:
    """Gzip a Data.lsf left plain (its writer died) to Data.lsf.gz. Returns the bytes of a
    cut-short last packet left out, None when there was nothing to do. Raises LogFolderBusy
    when a running writer has it open."""
    plain = folder / DATA_LSF
    if not plain.is_file():
        return None
    if lsf_in_use(plain):
        raise LogFolderBusy(f"{plain} is being written by a running actor")
    return compress_lsf(plain)


def write_imc_xml(folder: Path, spec: ImcSpec) -> Path:
    """Write ``spec`` as the folder's IMC.xml.gz (replacing one that is there)."""
    folder.mkdir(parents=True, exist_ok=True)
    write_gzip(folder / IMC_XML_GZ, spec.xml, "IMC.xml")
    return folder / IMC_XML_GZ


def folder_imc_xml(folder: Path, names: Iterable[str]) -> ImcSpec | None:
    """The folder's IMC.xml.gz if it is there, reads and matches imcpy for ``names``."""
    path = folder / IMC_XML_GZ
    if not path.is_file():
        return None
    try:
        spec = load_imc_xml(path)
        spec.check(names)
    except ImcSpecError:
        return None
    return spec


_NESTED: dict[type, tuple[str, ...]] = {}


def _nested_fields(cls: type) -> tuple[str, ...]:
    """The fields of a message type that hold messages (an inline message or a list)."""
    if cls not in _NESTED:
        blank = cls()
        _NESTED[cls] = tuple(
            k for k, v in vars(cls).items() if isinstance(v, property)
            and (getattr(blank, k) is None or type(getattr(blank, k)).__name__.startswith(
                "MessageList")))
    return _NESTED[cls]


def message_names(messages: Iterable[imcpy.Message]) -> set[str]:
    """The names of the message types in ``messages``, with those carried inside them."""
    names: set[str] = set()
    stack = list(messages)
    while stack:
        msg = stack.pop()
        names.add(type(msg).__name__)
        for key in _nested_fields(type(msg)):
            value = getattr(msg, key)
            if isinstance(value, imcpy.Message):
                stack.append(value)
            elif value is not None:
                stack.extend(value)
    return names
