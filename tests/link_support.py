"""A link that delivers every message at once, in range, for sharing tests without a link
model."""

from __future__ import annotations


class InstantLink:
    """The link timing a :class:`~auvsampler.agent.sharing.PeerSharing` reads: no loss, no
    delay, no range limit."""

    sent = lost = 0
    uses_distance = False

    def delivery_time_s(self, *args: object) -> float:
        return 0.0

    def in_range(self, distance_m: float) -> bool:
        return True
