"""The link model between vehicles."""

from __future__ import annotations

import numpy as np

from auvsampler.mission.config import CommunicationConfig
from auvsampler.mission.links import LinkModel


def link(**kw: float | str) -> LinkModel:
    return LinkModel(CommunicationConfig(**kw), np.random.default_rng(1))


def test_modes() -> None:
    assert link(mode="none").delivery_time_s("a", "b", 10.0, 100) is None
    assert link(mode="perfect").delivery_time_s("a", "b", 10.0, 100) == 10.0
    assert link(mode="perfect", range_m=10.0).in_range(1e9)


def test_latency_range_and_bandwidth() -> None:
    m = link(mode="link", latency_s=5.0, range_m=1000.0, bytes_per_s=10.0)
    assert not m.in_range(2000.0) and m.in_range(1000.0)
    assert m.delivery_time_s("a", "b", 0.0, 100) == 15.0
    # the link is busy sending the first message until t = 10 s
    assert m.delivery_time_s("a", "b", 1.0, 50) == 20.0
    assert m.delivery_time_s("b", "a", 1.0, 50) == 11.0


def test_surfacing_windows() -> None:
    m = link(mode="link", surfacing_interval_s=900.0)
    assert m.delivery_time_s("a", "b", 100.0, 10) == 900.0
    assert m.delivery_time_s("a", "b", 1800.0, 10) == 1800.0


def test_loss_rate() -> None:
    m = link(mode="link", loss_probability=0.3)
    got = [m.delivery_time_s("a", "b", 0.0, 1) for _ in range(4000)]
    lost = sum(g is None for g in got) / len(got)
    assert 0.27 < lost < 0.33
    assert m.lost == sum(g is None for g in got)
    assert not link(mode="link", loss_probability=1.0).connected
