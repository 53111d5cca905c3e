"""Per-cell aggregation of raw samples into observations the GP assimilates.

A vehicle samples about once a second; the samples taken while it is inside one cell of one
depth layer are averaged into one :class:`~auvsampler.model.Observation`, closed when the vehicle
leaves the cell or the layer (or when the caller closes it, e.g. at a waypoint). Every sample
counts for exactly one observation.
"""

from __future__ import annotations

from dataclasses import dataclass

from auvsampler.grid import Cell
from auvsampler.model import Observation


@dataclass
class _OpenCell:
    cell: Cell
    layer: int = 0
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
    """Averages one vehicle's consecutive samples per cell; ids are ``"<source>/<sequence>"``."""

    def __init__(self, source: str, noise_var_c2: float, first_sequence: int = 0) -> None:
        if not noise_var_c2 > 0:
            raise ValueError(f"noise_var_c2 must be positive, got {noise_var_c2}")
        self.source = source
        self.noise_var_c2 = float(noise_var_c2)
        self.next_sequence = int(first_sequence)
        self._open: _OpenCell | None = None

    def add(self, time_s: float, cell: Cell | None, value_c: float, layer: int = 0
            ) -> ClosedCell | None:
        """Add one sample taken in ``cell`` of depth ``layer`` (cell None: outside the grid or
        on land, not counted).

        Returns the observation of the previous cell when this sample starts a new one (another
        cell, or the same cell in another layer).
        """
        closed = None
        if self._open is not None and (self._open.cell != cell or self._open.layer != layer):
            closed = self.close()
        if cell is None:
            return closed
        if self._open is None:
            self._open = _OpenCell(cell, layer)
        self._open.total_c += float(value_c)
        self._open.n_samples += 1
        self._open.last_time_s = float(time_s)
        return closed

    def close(self) -> ClosedCell | None:
        """Close the open cell now; None when nothing was collected."""
        current, self._open = self._open, None
        if current is None or current.n_samples == 0:
            return None
        obs = Observation(
            cell=current.cell,
            value_c=current.total_c / current.n_samples,
            noise_var_c2=self.noise_var_c2,
            sample_id=f"{self.source}/{self.next_sequence}",
            time_s=current.last_time_s,
            source=self.source,
            layer=current.layer,
        )
        self.next_sequence += 1
        return ClosedCell(obs, current.n_samples)
