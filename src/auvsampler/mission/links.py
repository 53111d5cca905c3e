"""Communication between vehicles: when (and whether) a message arrives.

The link model is shared by the fast simulator and, for what an actor sends, the IMC actor: given
a message's send time and size it answers the time the peer receives it, or None when it is
lost; the receiver asks it whether the sender was in range (:meth:`LinkModel.in_range`).
"""

from __future__ import annotations

import math

import numpy as np

from auvsampler.mission.config import CommunicationConfig


class LinkModel:
    """Loss, latency, range, bandwidth and surfacing windows of one fleet's links.

    ``mode = "none"`` loses everything, ``"perfect"`` delivers everything at once, ``"link"``
    applies the configured impairments. Bandwidth is modelled per directed link: a message starts
    sending when the previous one on that link has finished. With a surfacing interval, messages
    leave only at the next multiple of the interval (when the vehicles are at the surface).
    """

    def __init__(self, config: CommunicationConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self._busy_until_s: dict[tuple[str, str], float] = {}
        self.sent = 0
        self.lost = 0

    @property
    def uses_distance(self) -> bool:
        """Whether the distance between the vehicles can change what happens to a message."""
        return self.config.mode == "link" and math.isfinite(self.config.range_m)

    @property
    def connected(self) -> bool:
        """False when nothing can ever be delivered."""
        return self.config.mode != "none" and self.config.loss_probability < 1.0

    def in_range(self, distance_m: float) -> bool:
        """Whether a message carries over ``distance_m`` (the receiver judges it, knowing both
        ends' positions as they are)."""
        return not self.uses_distance or distance_m <= self.config.range_m

    def delivery_time_s(self, sender: str, receiver: str, send_time_s: float, size_bytes: int
                        ) -> float | None:
        """When ``receiver`` gets a message ``sender`` sent (if it is in range), or None if it
        never arrives."""
        self.sent += 1
        cfg = self.config
        if cfg.mode == "none":
            self.lost += 1
            return None
        if cfg.mode == "perfect":
            return send_time_s
        if cfg.loss_probability > 0 and self.rng.random() < cfg.loss_probability:
            self.lost += 1
            return None
        start = send_time_s
        if cfg.surfacing_interval_s > 0:
            start = math.ceil(start / cfg.surfacing_interval_s) * cfg.surfacing_interval_s
        key = (sender, receiver)
        start = max(start, self._busy_until_s.get(key, -math.inf))
        duration = 0.0 if math.isinf(cfg.bytes_per_s) else size_bytes / cfg.bytes_per_s
        self._busy_until_s[key] = start + duration
        return start + duration + cfg.latency_s
