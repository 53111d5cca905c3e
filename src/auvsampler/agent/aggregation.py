"""Per-cell aggregation of raw samples into observations the GP assimilates.

A vehicle samples about once a second; the samples taken while it is inside one horizontal cell
are averaged per depth layer, one :class:`~auvsampler.model.Observation` for each layer it
sampled there. A yo-yo passing a layer several times inside one cell thus gives that layer one
observation. All of a cell's layers close together, when the vehicle leaves the cell (or when
the caller closes them, e.g. at a waypoint). Every sample counts for exactly one observation.
"""

from __future__ import annotations

from dataclasses import dataclass

from auvsampler.grid import Cell
from auvsampler.model import Observation


@dataclass
class _OpenLayer:
    total_c: float = 0.0
    n_samples: int = 0
    last_time_s: float = 0.0


@dataclass(frozen=True)
class ClosedCell:
    """An observation together with how many samples it averages."""

    observation: Observation
    n_samples: int

    @property
    def layer(self) -> int:
        """The depth layer of the observation."""
        return self.observation.layer


class CellAggregator:
    """Averages one vehicle's samples per layer while it stays in one cell; ids are
    ``"<source>/<sequence>"``, numbered in layer order when a cell closes."""

    def __init__(self, source: str, noise_var_c2: float, first_sequence: int = 0) -> None:
        if not noise_var_c2 > 0:
            raise ValueError(f"noise_var_c2 must be positive, got {noise_var_c2}")
        self.source = source
        self.noise_var_c2 = float(noise_var_c2)
        self.next_sequence = int(first_sequence)
        self._cell: Cell | None = None
        self._layers: dict[int, _OpenLayer] = {}

    def add(self, time_s: float, cell: Cell | None, value_c: float, layer: int = 0
            ) -> list[ClosedCell]:
        """Add one sample taken in ``cell`` at depth ``layer`` (cell None: outside the grid or
        on land, not counted).

        Returns the observations of the previous cell's layers when this sample is in another
        cell (or off the grid); another layer of the same cell closes nothing.
        """
        closed = self.close() if cell != self._cell else []
        if cell is None:
            return closed
        self._cell = cell
        acc = self._layers.setdefault(int(layer), _OpenLayer())
        acc.total_c += float(value_c)
        acc.n_samples += 1
        acc.last_time_s = float(time_s)
        return closed

    def close(self) -> list[ClosedCell]:
        """Close the open cell now, one observation per layer sampled in it (layer order)."""
        cell, layers = self._cell, self._layers
        self._cell, self._layers = None, {}
        closed = []
        for layer in sorted(layers):
            assert cell is not None  # samples open a layer only in a cell
            acc = layers[layer]
            obs = Observation(
                cell=cell,
                value_c=acc.total_c / acc.n_samples,
                noise_var_c2=self.noise_var_c2,
                sample_id=f"{self.source}/{self.next_sequence}",
                time_s=acc.last_time_s,
                source=self.source,
                layer=layer,
            )
            self.next_sequence += 1
            closed.append(ClosedCell(obs, acc.n_samples))
        return closed
