"""Sharing with peers, between the decision core and the IMC sockets.

:class:`PeerSharing` turns the vehicle's new cells and state into HistoricData messages for
each peer (:mod:`~auvsampler.imc.peer_codec`), decides what each peer still lacks
(:mod:`~auvsampler.agent.peer_exchange`) and passes every message through the mission's link
model (:class:`~auvsampler.mission.links.LinkModel`: loss, latency, range, bandwidth), handing the
survivors to ``deliver(peer, message, delay_s)``. Incoming messages come back as observations
for the core. Times are mission seconds; on the wire they are POSIX vehicle time
(``start_posix_s + t``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import imcpy

from auvsampler.agent.peer_exchange import PeerExchange, PeerStatus, SharedCell, parse_sample_id
from auvsampler.grid import Cell, MissionGrid
from auvsampler.imc.messages import distance_m
from auvsampler.imc.peer_codec import decode_share, encode_share, message_size_bytes
from auvsampler.mission.links import LinkModel
from auvsampler.model import Observation

logger = logging.getLogger("auvsampler.actor")

Deliver = Callable[[str, imcpy.HistoricData, float], None]
"""deliver(peer, message, delay_s): send now (delay 0) or after ``delay_s`` mission seconds."""


@dataclass
class Received:
    """What one message from a peer brought."""

    observations: list[Observation]
    status: PeerStatus | None
    heard_again: bool
    """The peer was silent (or never heard) before this message."""


class PeerSharing:
    """One vehicle's side of sharing cells, destination and position with its peers."""

    def __init__(self, vehicle: str, peers: Sequence[str], grid: MissionGrid, sys_id: int,
                 depth_m: float, noise_var_c2: float, links: LinkModel, deliver: Deliver, *,
                 resend_after_s: float = 30.0, silence_s: float = 60.0) -> None:
        self.vehicle = vehicle
        self.peers = tuple(peers)
        self.grid = grid
        self.sys_id = sys_id
        self.depth_m = float(depth_m)
        self.noise_var_c2 = float(noise_var_c2)
        self.links = links
        self.deliver = deliver
        self.exchange = PeerExchange(vehicle, self.peers, resend_after_s=resend_after_s,
                                     silence_s=silence_s)
        self.start_posix_s = 0.0
        self.prior_sent = 0
        self.prior_lost = 0
        self.encode_errors = 0

    # -- counters and the link model --------------------------------------------------------
    @property
    def messages_sent(self) -> int:
        return self.prior_sent + self.links.sent

    @property
    def messages_lost(self) -> int:
        return self.prior_lost + self.links.lost

    def set_link_model(self, links: LinkModel) -> None:
        """Use another link model from now on (message counts carry over)."""
        self.prior_sent += self.links.sent
        self.prior_lost += self.links.lost
        self.links = links

    # -- own cells --------------------------------------------------------------------------
    def shared_cell(self, o: Observation) -> SharedCell:
        return SharedCell(self.vehicle, parse_sample_id(o.sample_id)[1], o.cell, o.value_c,
                          self.start_posix_s + o.time_s)

    def add_own(self, observations: Sequence[Observation]) -> None:
        self.exchange.add_own([self.shared_cell(o) for o in observations])

    def add_received(self, source: str, observations: Sequence[Observation]) -> None:
        """Cells of ``source`` already held (a resumed log): acknowledged, never merged again."""
        self.exchange.receive(source, [
            SharedCell(source, parse_sample_id(o.sample_id)[1], o.cell, o.value_c, 0.0)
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
            msgs = encode_share(self.grid, self.sys_id, status=status, cells=cells,
                                depth_m=self.depth_m)
        except ValueError as exc:
            self.encode_errors += 1
            logger.warning("%s: cannot encode cells for %s: %s", self.vehicle, peer, exc)
            return
        distance = 0.0
        theirs = self.exchange.peers[peer].status
        if (theirs is not None and theirs.lat_deg is not None and status.lat_deg is not None
                and status.lon_deg is not None and theirs.lon_deg is not None):
            distance = distance_m(status.lat_deg, status.lon_deg, theirs.lat_deg,
                                  theirs.lon_deg)
        for msg in msgs:
            when = self.links.delivery_time_s(self.vehicle, peer, t, message_size_bytes(msg),
                                              distance)
            if when is not None:
                self.deliver(peer, msg, max(0.0, when - t))

    # -- receiving --------------------------------------------------------------------------
    def receive(self, peer: str, msg: imcpy.HistoricData, t: float) -> Received:
        """A message from ``peer``; raises ShareFormatError when it is malformed."""
        packet = decode_share(msg, self.grid)
        heard_again = False
        if packet.status is not None:
            heard_again = self.exchange.on_status(peer, packet.status, t)
        fresh = self.exchange.receive(peer, packet.cells)
        obs = [Observation(cell=c.cell, value_c=c.value_c, noise_var_c2=self.noise_var_c2,
                           sample_id=c.sample_id,
                           time_s=min(max(c.time_posix_s - self.start_posix_s, 0.0), t),
                           source=c.source) for c in fresh]
        return Received(obs, packet.status, heard_again)

    def newly_silent(self, t: float) -> list[str]:
        return self.exchange.newly_silent(t)
