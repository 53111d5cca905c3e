"""Sharing with peers: what a vehicle sends each peer and when, whatever carries it.

:class:`PeerSharing` is the policy both transports use. It turns the vehicle's new cells and
its state into messages through a :class:`ShareCodec` (the mission's wire format), decides what
each peer still lacks (:class:`~auvsampler.agent.peer_exchange.PeerExchange`: acknowledgements,
resends and relay of other vehicles' cells), passes every message through the mission's link
model (loss, latency, bandwidth, surfacing: ``links.delivery_time_s``) and hands the survivors
to a carrier, ``send(peer, message, delay_s)``: the in-process one of the fast simulator or IMC
over UDP. The vehicle's state goes out every :func:`share_period_s`; new cells as soon as they
close. Times are mission seconds; in messages they are POSIX vehicle time
(``start_posix_s + t``).

Range is judged where a message arrives, from positions both ends know now: the sender's, as
its message states it, and the receiver's last fix. (The sender knows the peer only where its
last heard state put it, which goes stale as soon as the peer is out of range.) Cells of other
vehicles are relayed (:func:`relay_after_s`); states are not: a relayed position or
destination of a vehicle out of range would be as old as its path through the fleet, and the
planners that use them (Voronoi regions, exclusion around a peer's destination) would share out
the area by where the vehicle was, not where it is; a peer's last state directly heard ages
the same way, but only while it is out of range.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from auvsampler.agent.peer_checks import PeerChecks
from auvsampler.agent.peer_exchange import (
    PeerExchange,
    PeerStatus,
    ShareAuthError,
    SharedCell,
    SharePacket,
    parse_sample_id,
)
from auvsampler.grid import Cell, MissionGrid
from auvsampler.model import Observation, observation_noise_var_c2

logger = logging.getLogger("auvsampler.sharing")

SHARE_PERIOD_S = 5.0
"""Mission seconds between state messages to each peer on a fast link."""
STATE_MESSAGE_BYTES = 130
"""About the size of a message holding only a vehicle's state."""

Send = Callable[[str, Any, float], None]
"""send(peer, message, delay_s): the carrier delivers ``message`` after ``delay_s`` mission s."""


class ShareCodec(Protocol):
    """A wire format for sharing messages."""

    def encode(self, status: PeerStatus | None, cells: Sequence[SharedCell]) -> list[Any]:
        """The messages carrying a state and/or cells (usually one)."""
        ...

    def size_bytes(self, message: Any) -> int:
        """Bytes of one message on the wire."""
        ...

    def decode(self, message: Any) -> SharePacket:
        """A message's content; raises ShareFormatError when it is malformed."""
        ...


class LinkTiming(Protocol):
    """The mission's link model as the policy uses it."""

    sent: int
    lost: int

    @property
    def uses_distance(self) -> bool:
        """Whether delivery depends on the distance between the vehicles."""
        ...

    def in_range(self, distance_m: float) -> bool:
        """Whether a message carries over ``distance_m``."""
        ...

    def delivery_time_s(self, sender: str, receiver: str, send_time_s: float, size_bytes: int
                        ) -> float | None: ...


def share_period_s(mode: str, surfacing_interval_s: float, bytes_per_s: float,
                   base_s: float = SHARE_PERIOD_S) -> float:
    """Mission seconds between state messages: ``base_s``, but no more often than the vehicles
    surface, and at most a quarter of a thin link's bandwidth."""
    period = float(base_s)
    if mode == "link":
        period = max(period, surfacing_interval_s)
        if math.isfinite(bytes_per_s):
            period = max(period, 4.0 * STATE_MESSAGE_BYTES / bytes_per_s)
    return period


def relay_after_s(share_period_s: float, latency_s: float, periods: float) -> float:
    """Mission seconds a peer's cell is held before it is relayed to a peer still lacking it:
    ``periods`` share periods and the latency. A peer's state, and with it its
    acknowledgement, leaves at most one share period after a cell reached it and takes
    ``latency_s`` to come back, so after a few periods a peer in the source's range has had the
    cell and said so (unless its states were lost)."""
    return periods * share_period_s + latency_s


@dataclass
class Received:
    """What one message from a peer brought."""

    observations: list[Observation]
    status: PeerStatus | None
    heard_again: bool
    """The peer was silent (or never heard) before this message."""


class PeerSharing:
    """One vehicle's side of sharing cells, destination and position with its peers
    (``relay_after_s``: relay peers' cells held that long; None: send only own cells;
    ``checks``: what received cells and states must pass, None: everything decoded)."""

    def __init__(self, vehicle: str, peers: Sequence[str], grid: MissionGrid,
                 noise_var_c2: float, links: LinkTiming, codec: ShareCodec, send: Send, *,
                 resend_after_s: float = 30.0, silence_s: float = 60.0,
                 relay_after_s: float | None = None, checks: PeerChecks | None = None,
                 sample_noise_var_c2: float = 0.0) -> None:
        self.vehicle = vehicle
        self.checks = checks
        self.peers = tuple(peers)
        self.grid = grid
        self.noise_var_c2 = float(noise_var_c2)
        self.sample_noise_var_c2 = float(sample_noise_var_c2)
        """Above 0 the cells carry their sample counts, which set their noise."""
        self.links = links
        self.codec = codec
        self.send = send
        self.exchange = PeerExchange(vehicle, self.peers, resend_after_s=resend_after_s,
                                     silence_s=silence_s, relay_after_s=relay_after_s)
        self.start_posix_s = 0.0
        self.prior_sent = 0
        self.prior_lost = 0
        self.bytes_sent = 0
        self.out_of_range = 0
        """Messages that arrived from a sender out of range (not heard)."""

    # -- counters and the link model --------------------------------------------------------
    @property
    def messages_sent(self) -> int:
        return self.prior_sent + self.links.sent

    @property
    def messages_lost(self) -> int:
        return self.prior_lost + self.links.lost

    def set_link_model(self, links: LinkTiming) -> None:
        """Use another link model from now on (message counts carry over)."""
        self.prior_sent += self.links.sent
        self.prior_lost += self.links.lost
        self.links = links

    # -- own cells --------------------------------------------------------------------------
    def shared_cell(self, o: Observation, source: str | None = None) -> SharedCell:
        """``o`` as it is sent (``source``: its vehicle, default this one)."""
        return SharedCell(self.vehicle if source is None else source,
                          parse_sample_id(o.sample_id)[1], o.cell, o.value_c,
                          self.start_posix_s + o.time_s, o.layer,
                          o.n_samples if self.sample_noise_var_c2 else 0)

    def add_own(self, observations: Sequence[Observation]) -> None:
        self.exchange.add_own([self.shared_cell(o) for o in observations])

    def add_received(self, source: str, observations: Sequence[Observation]) -> None:
        """Cells of ``source`` already held (a resumed log): acknowledged, never merged again,
        relayed like any other."""
        self.exchange.receive(source, [self.shared_cell(o, source) for o in observations],
                              -math.inf)

    # -- sending ----------------------------------------------------------------------------
    def status(self, t: float, lat_deg: float | None, lon_deg: float | None, depth_m: float,
               destination: Cell | None) -> PeerStatus:
        return PeerStatus(self.vehicle, self.start_posix_s + t, lat_deg, lon_deg, depth_m,
                          destination, self.exchange.acks())

    def share(self, t: float, status: PeerStatus, *, cells_only: bool = False) -> None:
        """Send each peer the cells it lacks and (unless ``cells_only`` and there are none)
        this vehicle's state."""
        for peer in self.peers:
            cells = self.exchange.due_cells(peer, t)
            if cells_only and not cells:
                continue
            self._send(peer, t, status, cells)

    def _send(self, peer: str, t: float, status: PeerStatus, cells: list[SharedCell]) -> None:
        try:
            msgs = self.codec.encode(status, cells)
        except ValueError as exc:
            logger.warning("%s: cannot encode cells for %s: %s", self.vehicle, peer, exc)
            return
        for msg in msgs:
            size = self.codec.size_bytes(msg)
            when = self.links.delivery_time_s(self.vehicle, peer, t, size)
            if when is not None:
                self.bytes_sent += size
                self.send(peer, msg, max(0.0, when - t))

    def _east_north(self, lat_deg: float | None, lon_deg: float | None
                    ) -> tuple[float, float] | None:
        """A position on the grid (None without one)."""
        if lat_deg is None or lon_deg is None:
            return None
        e, n = self.grid.latlon_to_east_north_m(lat_deg, lon_deg)
        return float(e), float(n)

    # -- receiving --------------------------------------------------------------------------
    def receive(self, peer: str, msg: Any, t: float,
                position: tuple[float, float] | None = None) -> Received:
        """A message from ``peer`` arriving where this vehicle is (``position``: lat, lon;
        None: unknown); nothing of it is heard when the sender is out of range. Raises
        ShareFormatError when it is malformed."""
        try:
            packet = self.codec.decode(msg)
        except ShareAuthError:
            if self.checks is None:
                raise
            self.checks.count(peer, "unauthenticated")
            return Received([], None, False)
        if not self._within_range(peer, packet.status, position):
            self.out_of_range += 1
            return Received([], None, False)
        cells, status = packet.cells, packet.status
        if self.checks is not None:
            cells = self.checks.cells(peer, packet, t, self.start_posix_s,
                                      self.exchange.held_cell)
            status = self.checks.status(peer, status)
        heard_again = False
        if status is not None:
            heard_again = self.exchange.on_status(peer, status, t)
        if not cells:  # a state alone
            return Received([], status, heard_again)
        fresh = self.exchange.receive(peer, cells, t)
        obs = [Observation(cell=c.cell, value_c=c.value_c,
                           noise_var_c2=observation_noise_var_c2(
                               self.noise_var_c2, self.sample_noise_var_c2, c.n_samples),
                           sample_id=c.sample_id,
                           time_s=min(max(c.time_posix_s - self.start_posix_s, 0.0), t),
                           source=c.source, layer=c.layer, n_samples=c.n_samples)
               for c in fresh]
        return Received(obs, status, heard_again)

    def _within_range(self, peer: str, status: PeerStatus | None,
                      position: tuple[float, float] | None) -> bool:
        """Whether the sender (where its message, else its last state, puts it) is within
        range of ``position``; True when either position is unknown."""
        if not self.links.uses_distance or position is None:
            return True
        if status is None:
            rec = self.exchange.peers.get(peer)
            status = None if rec is None else rec.status
        if status is None:
            return True
        there = self._east_north(status.lat_deg, status.lon_deg)
        here = self._east_north(*position)
        if there is None or here is None:
            return True
        return self.links.in_range(math.hypot(there[0] - here[0], there[1] - here[1]))

    def newly_silent(self, t: float) -> list[str]:
        return self.exchange.newly_silent(t)
