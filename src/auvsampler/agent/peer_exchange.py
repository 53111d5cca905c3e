"""Bookkeeping of cell sharing with peers: what was sent, what they hold, what is new.

Delivery is made reliable by repetition, not by a protocol: each actor keeps every cell it
measured; a peer's state carries an acknowledgement per source (``N``: it holds every cell of
that source numbered below ``N``), and cells at or above it are sent again once
``resend_after_s`` have passed since they last went to that peer. When a peer that fell silent
is heard again, everything it lacks becomes due at once (in chunks of ``max_cells``). Received
cells are kept by ``sample_id``, so repeats and reordering change nothing. No IMC here; times
are mission seconds of the local vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from auvsampler.grid import Cell


@dataclass(frozen=True)
class SharedCell:
    """One per-cell aggregate as it travels between actors (``layer``: its depth layer)."""

    source: str
    sequence: int
    cell: Cell
    value_c: float
    time_posix_s: float
    layer: int = 0

    @property
    def sample_id(self) -> str:
        return f"{self.source}/{self.sequence}"


@dataclass(frozen=True)
class PeerStatus:
    """A sender's state: where its vehicle is and goes, and which cells it holds."""

    vehicle: str
    time_posix_s: float
    lat_deg: float | None = None
    lon_deg: float | None = None
    depth_m: float = 0.0
    destination: Cell | None = None
    acks: dict[str, int] = field(default_factory=dict)


class ShareFormatError(ValueError):
    """A message that is not (well-formed) auvsampler sharing."""


@dataclass
class SharePacket:
    """What one sharing message holds: the sender's state and/or cells."""

    status: PeerStatus | None = None
    cells: list[SharedCell] = field(default_factory=list)
    skipped: int = 0
    """Items that were not ours or lay outside the grid (ignored)."""


def parse_sample_id(sample_id: str) -> tuple[str, int]:
    """``"source/sequence"`` -> (source, sequence); ValueError for another form."""
    source, sep, seq = str(sample_id).rpartition("/")
    if not sep or not source or not seq.isdigit():
        raise ValueError(f"sample id {sample_id!r} is not of the form SOURCE/SEQUENCE")
    return source, int(seq)


@dataclass
class PeerRecord:
    """What is known of one peer."""

    name: str
    holds_of_mine: int = 0
    """Its acknowledgement of this vehicle's cells (every sequence below is held)."""
    heard_s: float = -math.inf
    last_sent_s: dict[int, float] = field(default_factory=dict)
    status: PeerStatus | None = None
    silent: bool = True
    cells_received: int = 0


class _Received:
    """Sequence numbers held of one source, with the length of the gap-free prefix."""

    def __init__(self) -> None:
        self.seqs: set[int] = set()
        self.prefix = 0

    def add(self, seq: int) -> bool:
        if seq in self.seqs:
            return False
        self.seqs.add(seq)
        while self.prefix in self.seqs:
            self.prefix += 1
        return True


class PeerExchange:
    """Sharing state of one vehicle (``vehicle``) with its ``peers`` (vehicle names)."""

    def __init__(self, vehicle: str, peers: Sequence[str], *, resend_after_s: float = 30.0,
                 max_cells: int = 60, silence_s: float = 60.0) -> None:
        if vehicle in peers:
            raise ValueError(f"vehicle {vehicle!r} cannot be its own peer")
        if not (resend_after_s > 0 and silence_s > 0 and max_cells >= 1):
            raise ValueError("resend_after_s and silence_s must be > 0, max_cells >= 1")
        self.vehicle = vehicle
        self.resend_after_s = float(resend_after_s)
        self.max_cells = int(max_cells)
        self.silence_s = float(silence_s)
        self.peers: dict[str, PeerRecord] = {p: PeerRecord(p) for p in peers}
        self.own: dict[int, SharedCell] = {}
        self._received: dict[str, _Received] = {}

    # -- own cells --------------------------------------------------------------------------
    def add_own(self, cells: Iterable[SharedCell]) -> None:
        for c in cells:
            if c.source != self.vehicle:
                raise ValueError(f"{c.sample_id} is not a cell of {self.vehicle}")
            self.own[c.sequence] = c

    def due_cells(self, peer: str, now_s: float, limit: int | None = None) -> list[SharedCell]:
        """Own cells ``peer`` lacks and was not sent recently (oldest first); marks them sent."""
        rec = self.peers[peer]
        limit = self.max_cells if limit is None else limit
        out: list[SharedCell] = []
        for seq in sorted(s for s in self.own if s >= rec.holds_of_mine):
            last = rec.last_sent_s.get(seq)
            if last is not None and now_s - last < self.resend_after_s:
                continue
            out.append(self.own[seq])
            if len(out) >= limit:
                break
        for c in out:
            rec.last_sent_s[c.sequence] = now_s
        return out

    # -- received cells and states ----------------------------------------------------------
    def receive(self, peer: str, cells: Iterable[SharedCell]) -> list[SharedCell]:
        """Cells a peer sent; returns those not held before (others' own cells only)."""
        fresh = []
        for c in cells:
            if c.source == self.vehicle:
                continue
            if self._received.setdefault(c.source, _Received()).add(c.sequence):
                fresh.append(c)
        if peer in self.peers:
            self.peers[peer].cells_received += len(fresh)
        return fresh

    def acks(self) -> dict[str, int]:
        """Per source, the number of its first cells all held (what a state message says)."""
        return {src: r.prefix for src, r in self._received.items()}

    def on_status(self, peer: str, status: PeerStatus, now_s: float) -> bool:
        """A peer's state arrived; returns True when the peer was silent before."""
        rec = self.peers[peer]
        was_silent = rec.silent
        if was_silent:
            rec.last_sent_s.clear()  # it may have missed everything sent meanwhile
        rec.silent = False
        rec.heard_s = now_s
        rec.status = status
        rec.holds_of_mine = int(status.acks.get(self.vehicle, 0))
        return was_silent

    def newly_silent(self, now_s: float) -> list[str]:
        """Peers not heard for ``silence_s``, reported once per silence."""
        out = []
        for rec in self.peers.values():
            if not rec.silent and now_s - rec.heard_s > self.silence_s:
                rec.silent = True
                out.append(rec.name)
        return out

    def unacknowledged(self, peer: str) -> int:
        rec = self.peers[peer]
        return sum(1 for s in self.own if s >= rec.holds_of_mine)
