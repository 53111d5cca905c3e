"""LSF logs of IMC traffic, for Neptus's mission review and `read_lsf`.

An LSF file is the concatenation of serialized IMC packets. The writer opens it with a
LoggingControl(STARTED) and closes it with LoggingControl(STOPPED), as DUNE's logger does.
A path ending in ".gz" is written gzip-compressed; a plain file can be gzipped when the writer
closes (`compress_lsf`: DUNE's Data.lsf.gz). While open, the file is locked (`lsf_in_use`), so
nothing compresses it under a running writer. `read_lsf` reads both, and a log folder
(:mod:`auvsampler.imc.log_folder`); imcpy's own LSFReader cannot be imported without pandas.
"""

from __future__ import annotations

import fcntl
import gzip
import logging
import os
import struct
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import imcpy

logger = logging.getLogger("auvsampler.imc")

DATA_LSF = "Data.lsf"
"""The LSF file of a log folder, as DUNE names it (``Data.lsf.gz`` once compressed)."""


class LsfWriter:
    """Append-only LSF log. Thread-safe; flushes every `flush_period_s` so a crash loses little.

    ``compress_at_close``: gzip a plain file to ``PATH.gz`` when closing (`compress_lsf`)."""

    def __init__(self, path: str | os.PathLike[str], src_id: int, log_name: str | None = None,
                 flush_period_s: float = 2.0, compress_at_close: bool = False):
        self.path = os.fspath(path)
        parent = os.path.dirname(self.path)
        if parent:
            os.makedirs(parent, exist_ok=True)
        self._src_id = src_id
        self._lock = threading.Lock()
        self._flush_period_s = flush_period_s
        self._last_flush = time.monotonic()
        self._compress = compress_at_close and not self.path.endswith(".gz")
        self._raw: BinaryIO = open(self.path, "ab")  # noqa: SIM115 - closed in close()
        try:
            fcntl.flock(self._raw, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._raw.close()
            raise RuntimeError(f"{self.path} is being written by another process") from None
        self._raw.truncate(0)
        self._fh: BinaryIO | None = self._raw
        if self.path.endswith(".gz"):
            self._fh = gzip.GzipFile(fileobj=self._raw, mode="wb")  # type: ignore[assignment]
        name = log_name or time.strftime("%Y%m%d/%H%M%S", time.gmtime())
        self._control(imcpy.LoggingControl.ControlOperationEnum.STARTED, name)
        self._name = name

    @property
    def closed(self) -> bool:
        return self._fh is None

    def _control(self, op: int, name: str) -> None:
        msg = imcpy.LoggingControl()
        msg.op = op
        msg.name = name
        msg.src = self._src_id
        msg.set_timestamp_now()
        self.write_message(msg)

    def write_packet(self, packet: bytes) -> None:
        """Append one serialized IMC packet (as sent or received on the wire)."""
        with self._lock:
            if self._fh is None:
                return
            self._fh.write(packet)
            now = time.monotonic()
            if now - self._last_flush >= self._flush_period_s:
                self._fh.flush()
                self._last_flush = now

    def write_message(self, msg: imcpy.Message) -> None:
        """Serialize and append a message (its header fields must already be set)."""
        self.write_packet(imcpy.Packet.serialize(msg))

    def close(self) -> None:
        """Write LoggingControl(STOPPED) and close the file (then gzip it, if asked); further
        writes are ignored. A failed gzip leaves the plain file, which reads as well."""
        if self._fh is None:
            return
        self._control(imcpy.LoggingControl.ControlOperationEnum.STOPPED, self._name)
        with self._lock:
            fh, self._fh = self._fh, None
            fh.close()
            self._raw.close()
        if self._compress:
            try:
                compress_lsf(self.path)
            except OSError as exc:
                logger.warning("cannot gzip %s (%s); the plain file is kept", self.path, exc)

    def __enter__(self) -> LsfWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_HEADER = struct.Struct("<HHHdHBHB")
_SYNC = 0xFE54
_FOOTER_SIZE = 2


def lsf_in_use(path: str | os.PathLike[str]) -> bool:
    """Whether an `LsfWriter` (of any process) has ``path`` open."""
    try:
        with open(path, "rb") as fh:
            fcntl.flock(fh, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except FileNotFoundError:
        return False
    return False


#: Bytes copied at a time when a log is gzipped (its size never in memory at once).
COPY_CHUNK_BYTES = 1 << 20


def _whole_packets_length(fh: BinaryIO, size: int) -> int:
    """The length of the file ``fh`` (``size`` bytes) without a last packet cut short (a crash
    while logging), read header by header. A file that is no LSF at some point is kept whole:
    only a cut-short tail is ever left out."""
    offset = 0
    while offset < size:
        if offset + _HEADER.size > size:
            return offset
        fh.seek(offset)
        sync, _mgid, length, *_ = _HEADER.unpack(fh.read(_HEADER.size))
        if sync != _SYNC:
            return size
        end = offset + _HEADER.size + length + _FOOTER_SIZE
        if end > size:
            return offset
        offset = end
    return offset


def _copy(source: BinaryIO, target: BinaryIO, n_bytes: int) -> None:
    left = n_bytes
    while left > 0:
        chunk = source.read(min(COPY_CHUNK_BYTES, left))
        if not chunk:
            raise OSError(f"{getattr(source, 'name', 'the log')}: ended {left} bytes early")
        target.write(chunk)
        left -= len(chunk)


def write_gzip(target: Path, data: bytes | tuple[BinaryIO, int], member: str) -> None:
    """Write ``data`` gzipped (as ``member``) to ``target``, replacing it at once when complete:
    a file cut short never has the target's name. ``data`` is bytes, or ``(file, n_bytes)``:
    the first ``n_bytes`` of an open file, copied a chunk at a time."""
    part = target.with_name(f".{target.name}.{os.getpid()}.{threading.get_ident()}.part")
    try:
        with open(part, "wb") as raw:
            with gzip.GzipFile(filename=member, fileobj=raw, mode="wb") as gz:
                if isinstance(data, bytes):
                    gz.write(data)
                else:
                    source, n_bytes = data
                    _copy(source, gz, n_bytes)  # type: ignore[arg-type]
            raw.flush()
            os.fsync(raw.fileno())
        os.replace(part, target)
    except BaseException:
        part.unlink(missing_ok=True)
        raise


def compress_lsf(path: str | os.PathLike[str]) -> int:
    """Gzip the plain LSF file ``path`` to ``path.gz`` (replacing one that is there), then
    remove ``path``: only once the gzip file is complete and in place. Returns the bytes of a
    last packet cut short that were left out (0 for a log closed cleanly). The file is read a
    chunk at a time (a long mission's log is tens of MB)."""
    plain = Path(path)
    with open(plain, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        keep = _whole_packets_length(fh, size)
        fh.seek(0)
        write_gzip(plain.with_name(plain.name + ".gz"), (fh, keep), plain.name)
    plain.unlink(missing_ok=True)
    return size - keep


def read_lsf(path: str | os.PathLike[str]) -> Iterator[imcpy.Message]:
    """Yield the messages of an LSF file (plain or gzip), or of a log folder's Data.lsf[.gz].
    Raises ValueError on a corrupt file, naming the byte offset; a truncated last packet (a
    crash while logging) ends the read."""
    p = os.fspath(path)
    if os.path.isdir(p):
        p = os.fspath(folder_lsf(Path(p)))
    with open(p, "rb") as fh:
        gz = fh.read(2) == b"\x1f\x8b"
    opener = gzip.open if gz else open
    with opener(p, "rb") as fh:
        data = fh.read()
    offset = 0
    while offset + _HEADER.size <= len(data):
        sync, _mgid, size, *_ = _HEADER.unpack_from(data, offset)
        if sync != _SYNC:
            raise ValueError(f"{p}: no IMC sync marker at byte {offset} (not an LSF file?)")
        end = offset + _HEADER.size + size + _FOOTER_SIZE
        if end > len(data):
            return
        try:
            msg = imcpy.Packet.deserialize(data[offset:end])
        except RuntimeError as exc:
            raise ValueError(f"{p}: corrupt packet at byte {offset}: {exc}") from None
        if msg is not None:
            yield msg
        offset = end


def folder_lsf(folder: Path) -> Path:
    """A log folder's LSF file: Data.lsf while (or if) it was left plain, else Data.lsf.gz.
    Raises FileNotFoundError when it has neither."""
    for name in (DATA_LSF, DATA_LSF + ".gz"):
        if (folder / name).is_file():
            return folder / name
    raise FileNotFoundError(2, f"no {DATA_LSF} or {DATA_LSF}.gz in the log folder", str(folder))
