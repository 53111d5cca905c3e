"""Checks on what peers send, before any of it reaches the map or the planner.

IMC over UDP has no authentication: anything on the vehicle network can send HistoricData as a
peer's actor, and a broken peer can send garbage. :class:`PeerChecks` passes a received cell
only when it is

- of a vehicle of the mission (``unknown_source``), numbered no higher than a vehicle could
  have closed cells by now (``implausible_sequence``: one cell per layer every time a vehicle
  at :data:`MAX_SPEED_M_S` crosses a cell, plus :data:`SEQUENCE_SLACK`), so that what a
  receiver keeps of every source stays bounded;
- on the grid and on one of its depth layers, with a finite value (``outside_grid``,
  ``unknown_layer``, ``not_finite``: the codec finds these while decoding);
- plausible: within the forecast's range widened by its margin (``implausible``, see
  :mod:`auvsampler.agent.plausible`);
- timed inside the mission (``time_outside_mission``: more than a mission's duration before
  the receiver's start, as a peer that set off earlier may be, or after its end, with
  :data:`CLOCK_SLACK_WALL_S` for vehicle clocks that disagree) and not after the receiver's
  own clock (``time_in_future``, the same slack);
- not a known sample id with other content (``id_reused``: a relay carries a cell exactly as
  its source sent it, so a second version is a fault or a forgery);
- within the rate the sharing policy can send (``rate_limited``): a token bucket per sending
  peer of :data:`RATE_CELLS_PER_PERIOD` cells a share period, :data:`BURST_CELLS` at once. A
  vehicle sends a peer at most 60 cells a share tick (a silent peer heard again catches up at
  that rate), so only a flood or a loop runs dry.

An actor also drops a peer's messages while
:data:`~auvsampler.actor.inputs.MAX_PENDING_PEER_MESSAGES` of them wait for its worker
(``queue_full``, counted here too). With a fleet key, a message without a valid tag is refused
whole (``unauthenticated``, one count per message; :mod:`auvsampler.imc.share_mac`). A peer's
state is kept only with a destination on the grid (``bad_destination``: the state is dropped,
the cells of its message are not). Rejects are counted per sending peer and reason
(:attr:`PeerChecks.rejects`), never raised; the vehicle's log and summary report them.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from auvsampler.agent.peer_exchange import PeerStatus, SharedCell, SharePacket
from auvsampler.agent.plausible import PlausibleRange
from auvsampler.grid import MissionGrid

CLOCK_SLACK_WALL_S = 600.0
"""How far two vehicles' clocks may disagree, in wall seconds, before a peer's cell time is
refused. Cell times are the vehicles' clocks, so it is compared as that many seconds of the
receiver's clock: ``vehicle_clock_rate`` times as many (a simulator running 50 times fast
counts 30 000 s; a real vehicle, and the fast simulator's mission seconds, 600)."""
RATE_CELLS_PER_PERIOD = 120.0
"""Cells a peer may send per share period on average (twice what the policy sends at most)."""
BURST_CELLS = 480.0
"""Cells a peer may send at once (the bucket's size)."""
MAX_SPEED_M_S = 5.0
"""Faster than any AUV of the fleet: bounds the cells a vehicle can have closed."""
SEQUENCE_SLACK = 100
VALUE_TOLERANCE_C = 1e-4
"""Two versions of one sample id whose values differ by more are different content."""

REASONS = ("unknown_source", "implausible_sequence", "outside_grid", "unknown_layer",
           "not_finite", "implausible", "time_outside_mission", "time_in_future", "id_reused",
           "rate_limited", "bad_destination", "queue_full", "unauthenticated")


@dataclass
class _Bucket:
    tokens: float
    at_s: float


@dataclass
class PeerChecks:
    """The checks of one receiving vehicle (see the module docstring).

    ``fleet`` names the mission's vehicles, ``duration_s`` is the mission's length,
    ``share_period_s`` the policy's share period (the rate limit's unit of time), all in
    mission seconds (the vehicle's clock).
    """

    grid: MissionGrid
    plausible: PlausibleRange
    fleet: frozenset[str]
    duration_s: float
    share_period_s: float
    vehicle_clock_rate: float = 1.0
    """Seconds of the vehicle's clock per wall second (a simulator's speed factor; 1 for a real
    vehicle and the fast simulator): what turns :data:`CLOCK_SLACK_WALL_S` into mission
    seconds."""
    rejects: Counter[tuple[str, str]] = field(default_factory=Counter)
    """(peer, reason) -> cells (or states) refused."""
    _buckets: dict[str, _Bucket] = field(default_factory=dict)
    _reported: Counter[tuple[str, str]] = field(default_factory=Counter)

    def cells(self, peer: str, packet: SharePacket, now_s: float, start_posix_s: float,
              held: Callable[[str, int], SharedCell | None]) -> list[SharedCell]:
        """The cells of ``packet`` (from ``peer``, at the receiver's mission time ``now_s``)
        that pass; ``held(source, sequence)`` is the cell already held under that id."""
        if not packet.cells and not packet.rejected:  # a state alone: nothing to count
            return []
        for reason, n in packet.rejected.items():
            self.rejects[peer, reason] += n
        # a peer may have set off up to a mission before this vehicle (no fleet start time)
        slack_s = self.clock_slack_s
        earliest = start_posix_s - self.duration_s - slack_s
        latest_in_mission = start_posix_s + self.duration_s + slack_s
        now_posix = start_posix_s + now_s + slack_s
        passed: list[SharedCell] = []
        for c in packet.cells:
            refused = self._reason(c, earliest, latest_in_mission, now_posix, held,
                                   self._max_sequence(now_s))
            if refused is None:
                passed.append(c)
            else:
                self.rejects[peer, refused] += 1
        allowed = self._allow(peer, len(passed), now_s)
        out = passed[:allowed]
        if len(passed) > allowed:
            self.rejects[peer, "rate_limited"] += len(passed) - allowed
        return out

    @property
    def clock_slack_s(self) -> float:
        """:data:`CLOCK_SLACK_WALL_S` in seconds of the vehicle's clock (mission seconds)."""
        return CLOCK_SLACK_WALL_S * self.vehicle_clock_rate

    def _reason(self, c: SharedCell, earliest: float, latest: float, now_posix: float,
                held: Callable[[str, int], SharedCell | None], max_sequence: int) -> str | None:
        if c.source not in self.fleet:
            return "unknown_source"
        if not 0 <= c.sequence <= max_sequence:
            return "implausible_sequence"
        if not self.grid.contains(c.cell):
            return "outside_grid"
        if not 0 <= c.layer < self.grid.n_layers:
            return "unknown_layer"
        if not (math.isfinite(c.value_c) and math.isfinite(c.time_posix_s)):
            return "not_finite"
        if not self.plausible.contains(c.value_c):
            return "implausible"
        if not earliest <= c.time_posix_s <= latest:
            return "time_outside_mission"
        if c.time_posix_s > now_posix:
            return "time_in_future"
        known = held(c.source, c.sequence)
        if known is not None and (known.cell != c.cell or known.layer != c.layer
                                  or abs(known.value_c - c.value_c) > VALUE_TOLERANCE_C
                                  or abs(known.time_posix_s - c.time_posix_s) > 1.0):
            return "id_reused"
        return None

    def _max_sequence(self, now_s: float) -> int:
        cell_s = self.grid.cell_size_m / MAX_SPEED_M_S
        return int((max(now_s, 0.0) + self.clock_slack_s) / cell_s * self.grid.n_layers) + \
            SEQUENCE_SLACK

    def _allow(self, peer: str, n: int, now_s: float) -> int:
        """How many of ``n`` cells the peer's bucket lets through now (taken from it)."""
        if n == 0:
            return 0
        rate = RATE_CELLS_PER_PERIOD / max(self.share_period_s, 1e-9)
        bucket = self._buckets.get(peer)
        if bucket is None:
            bucket = self._buckets[peer] = _Bucket(BURST_CELLS, now_s)
        bucket.tokens = min(BURST_CELLS, bucket.tokens + rate * max(0.0, now_s - bucket.at_s))
        bucket.at_s = max(bucket.at_s, now_s)
        allowed = min(n, int(bucket.tokens))
        bucket.tokens -= allowed
        return allowed

    def status(self, peer: str, status: PeerStatus | None) -> PeerStatus | None:
        """``status`` when it can be used, else None (counted)."""
        if status is None:
            return None
        if status.destination is not None and not self.grid.contains(status.destination):
            self.rejects[peer, "bad_destination"] += 1
            return None
        return status

    def count(self, peer: str, reason: str, n: int = 1) -> None:
        """Count ``n`` rejects found elsewhere (a transport's own guard)."""
        self.rejects[peer, reason] += n

    def restore(self, by_peer: Mapping[str, Mapping[str, int]]) -> None:
        """Take back the counts a resumed mission's log holds (as :meth:`by_peer` gives them);
        they count as reported."""
        for peer, reasons in by_peer.items():
            for reason, n in reasons.items():
                self.rejects[peer, reason] += int(n)
        self._reported = Counter(self.rejects)

    def by_peer(self) -> dict[str, dict[str, int]]:
        """Rejects per sending peer and reason (what the summary holds)."""
        out: dict[str, dict[str, int]] = {}
        for (peer, reason), n in sorted(self.rejects.items()):
            out.setdefault(peer, {})[reason] = int(n)
        return out

    def new_since_report(self) -> dict[str, dict[str, int]] | None:
        """The counts when some were added since the last call (None otherwise)."""
        if (not self.rejects and not self._reported) or self.rejects == self._reported:
            return None
        self._reported = Counter(self.rejects)
        return self.by_peer()


def reject_counts(checks: Sequence[PeerChecks | None]) -> dict[str, dict[str, int]]:
    """Rejects of several receivers added up per sending peer and reason."""
    total: Counter[tuple[str, str]] = Counter()
    for c in checks:
        if c is not None:
            total.update(c.rejects)
    out: dict[str, dict[str, int]] = {}
    for (peer, reason), n in sorted(total.items()):
        out.setdefault(peer, {})[reason] = int(n)
    return out
