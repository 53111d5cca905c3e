"""The temperatures a measurement of the mission area may plausibly take, from the forecast.

The ocean model's time steps and the prior on the mission grid span what the forecast expects
(on the default mission's grid 7.36 to 7.85 C, over the volume scenario's six layers 7.36
to 8.31 C).
Real water may be off the forecast by some degrees (an upwelling, a plume the model misses),
so a value is taken as plausible up to :data:`PLAUSIBLE_MARGIN_C` outside that span; what lies
further out is a broken sensor or a broken (or hostile) peer. Quality control calls values more
than :data:`EXPECTED_MARGIN_C` outside the forecast's span suspect (the QARTOD gross-range test's
"user span"), those beyond the plausible range failed (its "sensor span").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PLAUSIBLE_MARGIN_C = 5.0
"""How far outside the forecast's span a measurement is still plausible."""
EXPECTED_MARGIN_C = 1.0
"""How far outside the forecast's span a measurement is still expected (not suspect)."""


@dataclass(frozen=True)
class PlausibleRange:
    """The forecast's span ``[forecast_low_c, forecast_high_c]`` and the margins around it."""

    forecast_low_c: float
    forecast_high_c: float
    margin_c: float = PLAUSIBLE_MARGIN_C
    expected_margin_c: float = EXPECTED_MARGIN_C

    @classmethod
    def of_forecast(cls, *arrays: np.ndarray) -> PlausibleRange:
        """The span of the finite values of ``arrays`` (time steps, prior: NaN on land)."""
        lows, highs = [], []
        for a in arrays:
            values = np.asarray(a, float)
            values = values[np.isfinite(values)]
            if values.size:
                lows.append(float(values.min()))
                highs.append(float(values.max()))
        if not lows:
            raise ValueError("the forecast has no finite temperature on the grid")
        return cls(min(lows), max(highs))

    @property
    def low_c(self) -> float:
        return self.forecast_low_c - self.margin_c

    @property
    def high_c(self) -> float:
        return self.forecast_high_c + self.margin_c

    def contains(self, value_c: float) -> bool:
        """Whether ``value_c`` is finite and plausible."""
        return math.isfinite(value_c) and self.low_c <= value_c <= self.high_c

    def expected(self, value_c: float) -> bool:
        """Whether ``value_c`` is within the forecast's span widened by the expected margin."""
        return (self.forecast_low_c - self.expected_margin_c <= value_c
                <= self.forecast_high_c + self.expected_margin_c)
