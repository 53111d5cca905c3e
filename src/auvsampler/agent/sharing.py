"""Sharing with peers: what a vehicle sends each peer and when, whatever carries it.

:class:`PeerSharing` is the policy both transports use. It turns the vehicle's new cells and
its state into messages through a :class:`ShareCodec` (the mission's wire format), decides what
each peer still lacks (:class:`~auvsampler.agent.peer_exchange.PeerExchange`: acknowledgements
and resends), passes every message through the mission's link model (loss, latency, range,
bandwidth: ``links.delivery_time_s``) and hands the survivors to a carrier,
``send(peer, message, delay_s)``: the in-process one of the fast simulator or IMC over UDP.
The vehicle's state goes out every :func:`share_period_s`; new cells as soon as they close.
Times are mission seconds; in messages they are POSIX vehicle time (``start_posix_s + t``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from auvsampler.agent.peer_exchange import (
    PeerExchange,
    PeerStatus,
    SharedCell,
    SharePacket,
    parse_sample_id,
)
from auvsampler.grid import Cell, MissionGrid
from auvsampler.model import Observation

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

    def delivery_time_s(self, sender: str, receiver: str, send_time_s: float, size_bytes: int,
                        distance_m: float) -> float | None: ...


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


@dataclass
class Received:
    """What one message from a peer brought."""

    observations: list[Observation]
    status: PeerStatus | None
    heard_again: bool
    """The peer was silent (or never heard) before this message."""


class PeerSharing:
    """One vehicle's side of sharing cells, destination and position with its peers."""

    def __init__(self, vehicle: str, peers: Sequence[str], grid: MissionGrid,
                 noise_var_c2: float, links: LinkTiming, codec: ShareCodec, send: Send, *,
                 resend_after_s: float = 30.0, silence_s: float = 60.0) -> None:
        self.vehicle = vehicle
        self.peers = tuple(peers)
        self.grid = grid
        self.noise_var_c2 = float(noise_var_c2)
        self.links = links
        self.codec = codec
        self.send = send
        self.exchange = PeerExchange(vehicle, self.peers, resend_after_s=resend_after_s,
                                     silence_s=silence_s)
        self.start_posix_s = 0.0
        self.prior_sent = 0
        self.prior_lost = 0
        self.bytes_sent = 0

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
    def shared_cell(self, o: Observation) -> SharedCell:
        return SharedCell(self.vehicle, parse_sample_id(o.sample_id)[1], o.cell, o.value_c,
                          self.start_posix_s + o.time_s, o.layer)

    def add_own(self, observations: Sequence[Observation]) -> None:
        self.exchange.add_own([self.shared_cell(o) for o in observations])

    def add_received(self, source: str, observations: Sequence[Observation]) -> None:
        """Cells of ``source`` already held (a resumed log): acknowledged, never merged again."""
        self.exchange.receive(source, [
            SharedCell(source, parse_sample_id(o.sample_id)[1], o.cell, o.value_c, 0.0, o.layer)
            for o in observations])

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
        distance = 0.0
        theirs = self.exchange.peers[peer].status
        if theirs is not None and self.links.uses_distance:
            here, there = self._east_north(status), self._east_north(theirs)
            if here is not None and there is not None:
                distance = math.hypot(there[0] - here[0], there[1] - here[1])
        for msg in msgs:
            size = self.codec.size_bytes(msg)
            when = self.links.delivery_time_s(self.vehicle, peer, t, size, distance)
            if when is not None:
                self.bytes_sent += size
                self.send(peer, msg, max(0.0, when - t))

    def _east_north(self, status: PeerStatus) -> tuple[float, float] | None:
        """A state's position on the grid (None without one)."""
        if status.lat_deg is None or status.lon_deg is None:
            return None
        e, n = self.grid.latlon_to_east_north_m(status.lat_deg, status.lon_deg)
        return float(e), float(n)

    # -- receiving --------------------------------------------------------------------------
    def receive(self, peer: str, msg: Any, t: float) -> Received:
        """A message from ``peer``; raises ShareFormatError when it is malformed."""
        packet = self.codec.decode(msg)
        heard_again = False
        if packet.status is not None:
            heard_again = self.exchange.on_status(peer, packet.status, t)
        fresh = self.exchange.receive(peer, packet.cells)
        obs = [Observation(cell=c.cell, value_c=c.value_c, noise_var_c2=self.noise_var_c2,
                           sample_id=c.sample_id,
                           time_s=min(max(c.time_posix_s - self.start_posix_s, 0.0), t),
                           source=c.source, layer=c.layer) for c in fresh]
        return Received(obs, packet.status, heard_again)

    def newly_silent(self, t: float) -> list[str]:
        return self.exchange.newly_silent(t)
