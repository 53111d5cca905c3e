"""The ocean-model time at which a sample taken at a mission time is read."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from auvsampler.mission.config import MissionConfig
from auvsampler.mission.mission_fields import MissionFields

if TYPE_CHECKING:
    from auvsampler.mission.assembly import TimedField


class _Opened(Protocol):
    mission: MissionConfig
    field: TimedField
    fields: MissionFields


class OceanTime:
    """``[truth] sampling = "static"``: always the truth time; ``"evolving"``: the mission start
    (``truth.start``, else the file's first step) plus the mission time."""

    def __init__(self, setup: _Opened) -> None:
        truth = setup.mission.truth
        self.evolving = truth.sampling == "evolving"
        self.truth_time_posix_s = float(setup.fields.truth_time_posix_s)
        start = truth.start_posix_s()
        self.start_posix_s = float(setup.field.time_posix_s[0]) if start is None else start
        self.last_step_posix_s = float(setup.field.time_posix_s[-1])

    def __call__(self, mission_s: np.ndarray) -> np.ndarray:
        t = np.asarray(mission_s, float)
        if self.evolving:
            return self.start_posix_s + t
        return np.full(t.shape, self.truth_time_posix_s)

    def clamped(self, mission_s: float) -> bool:
        """True when the sample time lies past the file's last step (it holds the last step)."""
        return bool(self.evolving and self.start_posix_s + mission_s > self.last_step_posix_s)
