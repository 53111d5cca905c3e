"""Sharing messages between IMC actors: the vehicle side of the mission runner's carrier port.

:class:`ImcCarrier` sends a vehicle's HistoricData to a peer's actor over UDP once the link
model's delay (vehicle seconds, in wall seconds at the vehicle's clock rate) is over, and names
the peer a received message came from. A peer whose actor is not known on the link when the
message is due does not get it (counted as undeliverable; the sharing policy resends).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import imcpy

from auvsampler.imc import VehicleLink


class ImcCarrier:
    """``carrier(sender, receiver, message, delay_s)`` over one actor's :class:`VehicleLink`;
    ``system_name_of(vehicle)`` is the IMC system name of a vehicle's actor."""

    def __init__(self, link: VehicleLink, peers: Sequence[str],
                 system_name_of: Callable[[str], str]) -> None:
        self.link = link
        self.peers = tuple(peers)
        self.system_name_of = system_name_of
        self.undeliverable = 0
        """Messages dropped because the peer's actor was not known on the link."""

    def __call__(self, sender: str, receiver: str, msg: imcpy.HistoricData, delay_s: float
                 ) -> None:
        """Send ``msg`` to ``receiver``'s actor after ``delay_s`` (any thread: the runner calls
        it in the worker)."""
        rate = max(self.link.vehicle_clock_rate or 1.0, 1e-3)
        delay_wall_s = delay_s / rate
        if delay_wall_s <= 1e-3:
            self.link.call_threadsafe(self._deliver, receiver, msg)
        else:
            self.link.call_later_threadsafe(delay_wall_s, self._deliver, receiver, msg)

    def _deliver(self, peer: str, msg: imcpy.HistoricData) -> None:
        if self.link.closed:
            return
        node = self.link.find_node(self.system_name_of(peer))
        if node is None:
            self.undeliverable += 1
            return
        self.link.send_to_system(node, msg)

    def peer_of(self, src: int) -> str | None:
        """The peer whose actor has IMC id ``src`` (None: not one of the peers)."""
        for sys_name in self.link.node_names(src):
            for peer in self.peers:
                if self.system_name_of(peer) == sys_name:
                    return peer
        return None
