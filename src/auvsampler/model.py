"""What the planner may ask of a vehicle's field model, and what an observation is.

The grid GP (``auvsampler.gp``) implements :class:`FieldModel`; planners depend only on this
protocol, so they never know how the model is computed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from auvsampler.grid import Cell, MissionGrid


@dataclass(frozen=True)
class Observation:
    """One assimilable measurement: the aggregate of the samples a vehicle took in one cell.

    ``sample_id`` is globally unique (e.g. ``"lauv-simulator-1/42"``); a model that already holds
    an observation with the same id ignores it, so data received twice from a peer is harmless.
    """

    cell: Cell
    value_c: float
    noise_var_c2: float
    sample_id: str
    time_s: float
    source: str = ""


@runtime_checkable
class FieldModel(Protocol):
    """A probabilistic temperature map over a mission grid (per-cell arrays of shape (nx, ny))."""

    grid: MissionGrid

    def mean_grid(self) -> np.ndarray:
        """Posterior mean in degrees Celsius; NaN on land."""
        ...

    def sd_grid(self) -> np.ndarray:
        """Posterior standard deviation in degrees Celsius; NaN on land."""
        ...

    def gradient_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Gradient of the posterior mean, (d/d ix, d/d iy) in degrees Celsius per metre.

        Taken along the grid's index axes (``ix`` grows westwards, ``iy`` northwards).
        """
        ...

    def variance_reduction_grid(self, noise_var_c2: float) -> np.ndarray:
        """For each cell: total posterior variance (summed over all sea cells, in C^2) that one
        observation there with this noise variance would remove. NaN on land."""
        ...

    def path_variance_reduction(self, cells: Sequence[Cell], noise_var_c2: float) -> float:
        """Total posterior variance (C^2) removed by observing every cell of ``cells`` jointly,
        without changing the model."""
        ...
