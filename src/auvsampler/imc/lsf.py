"""LSF logs of IMC traffic, for Neptus's mission review and `read_lsf`.

An LSF file is the concatenation of serialized IMC packets. The writer opens it with a
LoggingControl(STARTED) and closes it with LoggingControl(STOPPED), as DUNE's logger does.
A path ending in ".gz" is written gzip-compressed (DUNE writes Data.lsf.gz). `read_lsf`
reads both (imcpy's own LSFReader needs pandas).
"""

from __future__ import annotations

import gzip
import os
import struct
import threading
import time
from collections.abc import Iterator
from typing import BinaryIO

import imcpy


class LsfWriter:
    """Append-only LSF log. Thread-safe; flushes every `flush_period_s` so a crash loses little."""

    def __init__(self, path: str | os.PathLike[str], src_id: int, log_name: str | None = None,
                 flush_period_s: float = 2.0):
        self.path = os.fspath(path)
        parent = os.path.dirname(self.path)
        if parent:
            os.makedirs(parent, exist_ok=True)
        self._src_id = src_id
        self._lock = threading.Lock()
        self._flush_period_s = flush_period_s
        self._last_flush = time.monotonic()
        self._fh: BinaryIO | None
        if self.path.endswith(".gz"):
            self._fh = gzip.open(self.path, "wb")  # type: ignore[assignment]  # noqa: SIM115
        else:
            self._fh = open(self.path, "wb")  # noqa: SIM115 - closed in close()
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
        """Write LoggingControl(STOPPED) and close the file; further writes are ignored."""
        if self._fh is None:
            return
        self._control(imcpy.LoggingControl.ControlOperationEnum.STOPPED, self._name)
        with self._lock:
            fh, self._fh = self._fh, None
            fh.close()

    def __enter__(self) -> LsfWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_HEADER = struct.Struct("<HHHdHBHB")
_SYNC = 0xFE54
_FOOTER_SIZE = 2


def read_lsf(path: str | os.PathLike[str]) -> Iterator[imcpy.Message]:
    """Yield the messages of an LSF file (plain or gzip). Raises ValueError on a corrupt file,
    naming the byte offset; a truncated last packet (a crash while logging) ends the read."""
    p = os.fspath(path)
    with open(p, "rb") as fh:
        gz = fh.read(2) == b"\x1f\x8b"
    opener = gzip.open if gz else open
    with opener(p, "rb") as fh:  # type: ignore[operator]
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
