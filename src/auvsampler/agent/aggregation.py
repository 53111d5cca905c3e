"""Per-cell aggregation of raw samples into observations the GP assimilates.

A vehicle samples about once a second; the samples taken while it is inside one horizontal cell
are averaged per depth layer, one :class:`~auvsampler.model.Observation` for each layer it
sampled there. A yo-yo passing a layer several times inside one cell thus gives that layer one
observation. All of a cell's layers close together, when the vehicle leaves the cell (or when
the caller closes them, e.g. at a waypoint). Every sample counts for exactly one observation.
With an :class:`~auvsampler.agent.along_track.AlongTrackShift` each observation is moved to its
cell's centre along the gradient the vehicle measured.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvsampler.agent.along_track import AlongTrackShift
from auvsampler.grid import Cell
from auvsampler.model import Observation, observation_noise_var_c2


@dataclass
class _OpenLayer:
    total_c: float = 0.0
    n_samples: int = 0
    last_time_s: float = 0.0
    total_x: float = 0.0  # sample positions, cell units (with a shift to the centre)
    total_y: float = 0.0
    n_placed: int = 0


@dataclass(frozen=True)
class ClosedCell:
    """An observation as its vehicle closed it."""

    observation: Observation

    @property
    def n_samples(self) -> int:
        """How many samples the observation averages."""
        return self.observation.n_samples

    @property
    def layer(self) -> int:
        """The depth layer of the observation."""
        return self.observation.layer


class CellAggregator:
    """Averages one vehicle's samples per layer while it stays in one cell; ids are
    ``"<source>/<sequence>"``, numbered in layer order when a cell closes. An observation's
    noise variance is ``noise_var_c2`` plus ``sample_noise_var_c2`` over its sample count; with
    ``along_track`` its value is moved to the cell's centre (samples given with positions)."""

    def __init__(self, source: str, noise_var_c2: float, first_sequence: int = 0, *,
                 sample_noise_var_c2: float = 0.0,
                 along_track: AlongTrackShift | None = None) -> None:
        if not noise_var_c2 > 0:
            raise ValueError(f"noise_var_c2 must be positive, got {noise_var_c2}")
        if not sample_noise_var_c2 >= 0:
            raise ValueError(f"sample_noise_var_c2 must be >= 0, got {sample_noise_var_c2}")
        self.source = source
        self.noise_var_c2 = float(noise_var_c2)
        self.sample_noise_var_c2 = float(sample_noise_var_c2)
        self.next_sequence = int(first_sequence)
        self._cell: Cell | None = None
        self._layers: dict[int, _OpenLayer] = {}
        self._along_track = along_track

    @property
    def wants_positions(self) -> bool:
        """Whether :meth:`add_many` uses the samples' positions (the shift to the centre)."""
        return self._along_track is not None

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

    def add_many(self, times_s: np.ndarray, ix: np.ndarray, iy: np.ndarray,
                 in_cell: np.ndarray, values_c: np.ndarray, layers: np.ndarray,
                 cell_x: np.ndarray | None = None, cell_y: np.ndarray | None = None
                 ) -> list[ClosedCell]:
        """:meth:`add` of each sample in turn (its cell ``(ix, iy)`` where ``in_cell``, else
        None), a run of samples in one cell at once: the same sums, added in the same order,
        and the same observations. ``cell_x, cell_y``: where the samples were taken, in cell
        units (:meth:`~auvsampler.grid.MissionGrid.cell_position`), for the shift to the
        centre."""
        n = len(times_s)
        if n == 0:
            return []
        in_cell = np.asarray(in_cell, bool)
        everywhere = bool(in_cell.all())
        if everywhere:
            kx, ky = ix, iy
        else:
            off = np.iinfo(np.int64).min  # one key for every sample in no cell
            kx, ky = np.where(in_cell, ix, off), np.where(in_cell, iy, off)
        starts = [0, *(np.flatnonzero((kx[1:] != kx[:-1]) | (ky[1:] != ky[:-1])) + 1).tolist()]
        layers = np.asarray(layers, np.int64)
        one_layer = bool((layers == layers[0]).all())
        times_list = np.asarray(times_s, float).tolist()
        values_list = np.asarray(values_c, float).tolist()
        closed: list[ClosedCell] = []
        for a, b in zip(starts, [*starts[1:], n], strict=True):
            cell = (int(ix[a]), int(iy[a])) if everywhere or in_cell[a] else None
            if cell != self._cell:
                closed += self.close()
            if cell is None:
                continue
            self._cell = cell
            if one_layer:
                groups: list[tuple[int, list[int] | range]] = [(int(layers[a]), range(a, b))]
            else:
                run = layers[a:b]
                groups = [(int(k), (a + np.flatnonzero(run == k)).tolist())
                          for k in np.unique(run)]
            for layer, at in groups:
                acc = self._layers.setdefault(layer, _OpenLayer())
                total = acc.total_c
                for k in at:  # one at a time, in order: the sums add() makes
                    total += values_list[k]
                acc.total_c = total
                acc.n_samples += len(at)
                acc.last_time_s = times_list[at[-1]]
                if self._along_track is not None and cell_x is not None and cell_y is not None:
                    acc.total_x += float(np.sum(cell_x[at]))
                    acc.total_y += float(np.sum(cell_y[at]))
                    acc.n_placed += len(at)
        return closed

    def close(self) -> list[ClosedCell]:
        """Close the open cell now, one observation per layer sampled in it (layer order)."""
        cell, layers = self._cell, self._layers
        self._cell, self._layers = None, {}
        closed = []
        for layer in sorted(layers):
            assert cell is not None  # samples open a layer only in a cell
            acc = layers[layer]
            value_c = acc.total_c / acc.n_samples
            if self._along_track is not None and acc.n_placed == acc.n_samples:
                value_c = self._along_track.value_at_centre(
                    cell, layer, acc.total_x / acc.n_samples, acc.total_y / acc.n_samples,
                    value_c, acc.last_time_s)
            obs = Observation(
                cell=cell,
                value_c=value_c,
                noise_var_c2=observation_noise_var_c2(self.noise_var_c2,
                                                      self.sample_noise_var_c2, acc.n_samples),
                sample_id=f"{self.source}/{self.next_sequence}",
                time_s=acc.last_time_s,
                source=self.source,
                layer=layer,
                n_samples=acc.n_samples,
            )
            self.next_sequence += 1
            closed.append(ClosedCell(obs))
        return closed
