"""Bookkeeping of cell sharing with peers: what was sent, what they hold, what is new.

Delivery is made reliable by repetition, not by a protocol: each vehicle keeps every cell it
holds, its own and those peers sent it, once each by (source, sequence); a peer's state carries
an acknowledgement per source (``N``: it holds every cell of that source numbered below ``N``),
and cells at or above it are sent again once ``resend_after_s`` have passed since they last
went to that peer (timed per peer, source and sequence; a time is forgotten once the peer
acknowledges the cell). Cells go only to peers heard from within ``silence_s``: one that
cannot answer cannot acknowledge, and sending it everything again and again would only load
the link. When a silent peer is heard again, everything it lacks becomes due at once (in
chunks of ``max_cells``).

Relay: with ``relay_after_s`` set, a vehicle also sends a peer the cells of other sources it
holds and the peer's acknowledgement shows it lacks, once they have been held that long (so
that where the source reaches the peer itself, its own transmission and the peer's
acknowledgement come first). Own cells come first in each message's budget of ``max_cells``,
relayed cells after them, taken in turn from each source. A cell reaches a vehicle out of the
source's range through any chain of vehicles in range of each other. Received cells are kept by
``sample_id``, so repeats, relays and reordering change nothing. No IMC here; times are mission
seconds of the local vehicle.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

from auvsampler.grid import Cell


@dataclass(frozen=True)
class SharedCell:
    """One per-cell aggregate as it travels between actors (``layer``: its depth layer;
    ``n_samples``: how many samples it averages, 0 when not sent)."""

    source: str
    sequence: int
    cell: Cell
    value_c: float
    time_posix_s: float
    layer: int = 0
    n_samples: int = 0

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


class ShareAuthError(ShareFormatError):
    """A sharing message without a valid tag of the fleet key, received with one."""


@dataclass
class SharePacket:
    """What one sharing message holds: the sender's state and/or cells."""

    status: PeerStatus | None = None
    cells: list[SharedCell] = field(default_factory=list)
    skipped: int = 0
    """Items that were not ours or lay outside the grid (ignored)."""
    rejected: Counter[str] = field(default_factory=Counter)
    """Cells dropped while decoding, per reason (``outside_grid``, ``unknown_layer``,
    ``not_finite``; see :mod:`auvsampler.agent.peer_checks`)."""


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
    acks: dict[str, int] = field(default_factory=dict)
    """Its acknowledgements (its last state's): per source, every sequence below is held."""
    heard_s: float = -math.inf
    last_sent_s: dict[tuple[str, int], float] = field(default_factory=dict)
    """When each unacknowledged cell (source, sequence) last went to it."""
    status: PeerStatus | None = None
    silent: bool = True
    cells_received: int = 0


class _Held:
    """The cells held of one source: each with the mission time it was first held, and the
    length of the gap-free prefix of sequence numbers."""

    def __init__(self) -> None:
        self.cells: dict[int, tuple[SharedCell, float]] = {}
        self.prefix = 0
        self.top = -1

    def add(self, cell: SharedCell, now_s: float) -> bool:
        seq = cell.sequence
        if seq in self.cells:
            return False
        self.cells[seq] = (cell, now_s)
        self.top = max(self.top, seq)
        while self.prefix in self.cells:
            self.prefix += 1
        return True

    def lacking(self, ack: int) -> Iterator[tuple[SharedCell, float]]:
        """Held cells numbered ``ack`` or above, in order."""
        start = max(ack, 0)
        if self.top + 1 - start <= 2 * len(self.cells):
            seqs: Iterable[int] = range(start, self.top + 1)  # numbers are mostly dense
        else:
            seqs = sorted(s for s in self.cells if s >= start)
        for seq in seqs:
            entry = self.cells.get(seq)
            if entry is not None:
                yield entry


class PeerExchange:
    """Sharing state of one vehicle (``vehicle``) with its ``peers`` (vehicle names)."""

    def __init__(self, vehicle: str, peers: Sequence[str], *, resend_after_s: float = 30.0,
                 max_cells: int = 60, silence_s: float = 60.0,
                 relay_after_s: float | None = None) -> None:
        if vehicle in peers:
            raise ValueError(f"vehicle {vehicle!r} cannot be its own peer")
        if not (resend_after_s > 0 and silence_s > 0 and max_cells >= 1):
            raise ValueError("resend_after_s and silence_s must be > 0, max_cells >= 1")
        if relay_after_s is not None and not relay_after_s >= 0:
            raise ValueError(f"relay_after_s must be >= 0, got {relay_after_s}")
        self.vehicle = vehicle
        self.resend_after_s = float(resend_after_s)
        self.max_cells = int(max_cells)
        self.silence_s = float(silence_s)
        self.relay_after_s = relay_after_s
        """None: only own cells are sent."""
        self.peers: dict[str, PeerRecord] = {p: PeerRecord(p) for p in peers}
        self._held: dict[str, _Held] = {vehicle: _Held()}

    # -- own cells --------------------------------------------------------------------------
    def add_own(self, cells: Iterable[SharedCell]) -> None:
        own = self._held[self.vehicle]
        for c in cells:
            if c.source != self.vehicle:
                raise ValueError(f"{c.sample_id} is not a cell of {self.vehicle}")
            own.add(c, -math.inf)

    def due_cells(self, peer: str, now_s: float, limit: int | None = None) -> list[SharedCell]:
        """Cells ``peer`` lacks and was not sent recently: own cells first (oldest first), then
        relayed ones held ``relay_after_s``, in turn from each source. Marks them sent. A
        silent peer gets none."""
        rec = self.peers[peer]
        if rec.silent:
            return []
        if self._all_acknowledged(rec):
            return []  # the usual state tick
        limit = self.max_cells if limit is None else limit
        out = list(self._due(rec, self.vehicle, now_s, limit, math.inf))
        if self.relay_after_s is not None and len(out) < limit:
            held_before = now_s - self.relay_after_s
            queues = [self._due(rec, src, now_s, limit, held_before)
                      for src in sorted(self._held) if src not in (self.vehicle, peer)]
            while queues and len(out) < limit:
                for q in list(queues):
                    c = next(q, None)
                    if c is None:
                        queues.remove(q)
                    else:
                        out.append(c)
                        if len(out) >= limit:
                            break
        for c in out:
            rec.last_sent_s[(c.source, c.sequence)] = now_s
        return out

    def _all_acknowledged(self, rec: PeerRecord) -> bool:
        """Whether ``rec`` acknowledged every cell it could be sent: this vehicle's and, when
        relaying, those held of every other source but the peer itself."""
        acks = rec.acks
        if self._held[self.vehicle].top >= acks.get(self.vehicle, 0):
            return False
        if self.relay_after_s is None:
            return True
        return all(held.top < acks.get(src, 0) for src, held in self._held.items()
                   if src != self.vehicle and src != rec.name)

    def _due(self, rec: PeerRecord, source: str, now_s: float, limit: int,
             held_before_s: float) -> Iterator[SharedCell]:
        """Cells of ``source`` ``rec`` lacks, held since before ``held_before_s`` and not sent
        within ``resend_after_s`` (at most ``limit``)."""
        held = self._held[source]
        ack = rec.acks.get(source, 0)
        if held.top < ack:  # every cell held is acknowledged
            return
        n = 0
        for c, since in held.lacking(ack):
            if n >= limit:
                return
            if since > held_before_s:
                continue
            last = rec.last_sent_s.get((source, c.sequence))
            if last is not None and now_s - last < self.resend_after_s:
                continue
            n += 1
            yield c

    # -- received cells and states ----------------------------------------------------------
    def receive(self, peer: str, cells: Iterable[SharedCell], now_s: float
                ) -> list[SharedCell]:
        """Cells a peer sent (its own or relayed) at ``now_s``; returns those not held before
        (cells of this vehicle are never taken back)."""
        fresh = []
        for c in cells:
            if c.source == self.vehicle:
                continue
            if self._held.setdefault(c.source, _Held()).add(c, now_s):
                fresh.append(c)
        if peer in self.peers:
            self.peers[peer].cells_received += len(fresh)
        return fresh

    def held_cell(self, source: str, sequence: int) -> SharedCell | None:
        """The cell held under ``source/sequence`` (None: none is)."""
        held = self._held.get(source)
        entry = None if held is None else held.cells.get(sequence)
        return None if entry is None else entry[0]

    def acks(self) -> dict[str, int]:
        """Per source, the number of its first cells all held (what a state message says)."""
        return {src: h.prefix for src, h in self._held.items() if src != self.vehicle}

    def on_status(self, peer: str, status: PeerStatus, now_s: float) -> bool:
        """A peer's state arrived; returns True when the peer was silent before."""
        rec = self.peers[peer]
        was_silent = rec.silent
        rec.silent = False
        rec.heard_s = now_s
        rec.status = status
        rec.acks = {src: int(n) for src, n in status.acks.items()}
        if was_silent:
            rec.last_sent_s.clear()  # it may have missed everything sent meanwhile
        elif rec.last_sent_s:
            rec.last_sent_s = {key: t for key, t in rec.last_sent_s.items()
                               if key[1] >= rec.acks.get(key[0], 0)}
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
        """Own cells ``peer`` has not acknowledged."""
        ack = self.peers[peer].acks.get(self.vehicle, 0)
        return sum(1 for _ in self._held[self.vehicle].lacking(ack))
