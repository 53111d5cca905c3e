"""What an observation is, how a sensor answers for the points it is asked, and the contract of
a vehicle's map of the field.

:class:`FieldModel` is what the planners' objectives read of a map; :class:`MapModel` adds what
the decision core and the metrics use to feed and query it. The grid GPs of ``auvsampler.gp``
(``GridGP`` and ``LearningGP``) implement both; callers depend only on these protocols, so
they never know how the map is computed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from auvsampler.grid import Cell, MissionGrid

SensorAnswer = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]
"""answer(times_s, lat_deg, lon_deg, depth_m, values_c): a sensor's values of the points it was
asked for, one per point (NaN: no value there); the mission's sensor port, the ocean-server
sensor and its client all hand values back through it."""


@dataclass(frozen=True)
class Observation:
    """One assimilable measurement: the aggregate of the samples a vehicle took in one cell.

    ``sample_id`` is globally unique (e.g. ``"lauv-simulator-1/42"``); a model that already holds
    an observation with the same id ignores it, so data received twice from a peer is harmless.
    ``layer`` is the depth layer of the cell (an index into the grid's ``depths_m``; 0 on a
    one-layer grid). ``n_samples`` is how many samples the value averages (0: not known).
    """

    cell: Cell
    value_c: float
    noise_var_c2: float
    sample_id: str
    time_s: float
    source: str = ""
    layer: int = 0
    n_samples: int = 0


def observation_noise_var_c2(nugget_var_c2: float, sample_noise_var_c2: float,
                             n_samples: int) -> float:
    """Noise variance of a cell mean of ``n_samples`` samples (C^2): the nugget (what does not
    average out: the water's variation inside a cell, the model's errors) plus each sample's
    own noise variance over the count (an unknown count, 0, as one sample)."""
    if not sample_noise_var_c2:
        return nugget_var_c2
    return nugget_var_c2 + sample_noise_var_c2 / max(int(n_samples), 1)


@runtime_checkable
class FieldModel(Protocol):
    """What a planner reads of a probabilistic temperature map over a mission grid (per-cell
    arrays of shape (nx, ny); a map of a volume of several depth layers gives
    ``grid.volume_shape`` (n_layers, nx, ny) arrays, NaN on each layer's land)."""

    grid: MissionGrid
    """The mission grid the map covers."""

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

    def sd_reduction_grid(self, noise_var_c2: float) -> np.ndarray:
        """For each cell: summed posterior standard deviation (over all sea cells, in C) that
        one observation there with this noise variance would remove. NaN on land."""
        ...

    def path_variance_reduction(self, cells: Sequence[Cell], noise_var_c2: float) -> float:
        """Total posterior variance (C^2) removed by observing every cell of ``cells`` jointly,
        without changing the model."""
        ...

    def path_sd_reduction(self, cells: Sequence[Cell], noise_var_c2: float) -> float:
        """Summed posterior standard deviation (C) removed by observing every cell of ``cells``
        jointly, without changing the model."""
        ...

    def path_variance_reductions(
            self, paths: Sequence[tuple[Sequence[Cell], Sequence[int] | None]],
            noise_var_c2: float) -> list[float]:
        """:meth:`path_variance_reduction` of each ``(cells, depth layers)`` path (layers None:
        layer 0), computed together."""
        ...

    def path_sd_reductions(
            self, paths: Sequence[tuple[Sequence[Cell], Sequence[int] | None]],
            noise_var_c2: float) -> list[float]:
        """:meth:`path_sd_reduction` of each ``(cells, depth layers)`` path, computed
        together."""
        ...


@runtime_checkable
class MapModel(FieldModel, Protocol):
    """A vehicle's map: a :class:`FieldModel` conditioned on the observations it is given."""

    def assimilate(self, observations: Iterable[Observation]) -> int:
        """Condition on observations; returns how many were new. One whose ``sample_id`` is
        held already is skipped; an invalid one (land, off the grid, a depth layer the map
        does not hold, non-finite value, non-positive noise) raises ValueError and leaves the
        map unchanged."""
        ...

    def has(self, sample_id: str) -> bool:
        """Whether an observation with this id is held."""
        ...

    @property
    def observations(self) -> Sequence[Observation]:
        """The observations held, in assimilation order, as they were given."""
        ...

    def set_time(self, time_s: float) -> None:
        """The mission time the map is read at: with ageing on (``[gp]
        ageing_rate_c2_per_s``), older observations count with more noise variance."""
        ...
