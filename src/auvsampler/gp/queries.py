"""The read side of the grid GP: per-cell outputs and what observing would remove.

:class:`MapQueries` is the part of :class:`~auvsampler.gp.gridgp.GridGP` that answers the
planners and metrics (``auvsampler.model.FieldModel``). It reads the posterior through
``_posterior`` (the backend with every held observation folded in) and scatters state vectors
with ``_cells``; every per-cell output has the shape ``_cells.shape``: ``(nx, ny)`` on one
layer, ``(n_layers, nx, ny)`` on a volume, NaN on land.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence

import numpy as np

from auvsampler.gp import reductions
from auvsampler.gp.cells import OceanCells
from auvsampler.gp.gradient import masked_gradient
from auvsampler.grid import Cell, MissionGrid

#: A path of cells and their depth layers (None: layer 0 for all).
Path = tuple[Sequence[Cell], Sequence[int] | None]

#: The key of the shared path reductions in a model's cache (which a copy does not take).
PATH_PREFIXES = "path_prefixes"


def finite_number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


class MapQueries:
    """Per-cell outputs and reductions of a grid GP (see the module docstring)."""

    grid: MissionGrid
    _cells: OceanCells
    _cache: dict[str, object]

    @property
    def _posterior(self) -> reductions.Backend:
        """The posterior, every observation folded in (the GP provides it)."""
        raise NotImplementedError

    def _cached(self, key: str, make: Callable[[], object]) -> np.ndarray:
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]  # type: ignore[return-value]

    def mean_grid(self) -> np.ndarray:
        """Posterior mean in C, shape (nx, ny) (a volume: (n_layers, nx, ny)), NaN on land.
        Every per-cell output has this shape."""
        return self._cached_mean().copy()

    def variance_grid(self) -> np.ndarray:
        """Posterior variance in C^2, NaN on land."""
        return self._cached(
            "var", lambda: self._cells.to_grid(np.maximum(self._posterior.var, 0.0))
        ).copy()

    def sd_grid(self) -> np.ndarray:
        """Posterior standard deviation in C, NaN on land."""
        return self._cached("sd", lambda: np.sqrt(self.variance_grid())).copy()

    def gradient_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Gradient of the posterior mean along (ix, iy) in C per metre (``numpy.gradient`` with
        spacing ``cell_size_m``; one-sided next to land, see :func:`masked_gradient`); of each
        layer of a volume."""
        gx, gy = self._cached("grad", self._gradient)
        return gx.copy(), gy.copy()

    def _gradient(self) -> tuple[np.ndarray, np.ndarray]:
        mean = self._cached_mean()
        if mean.ndim == 2:
            return masked_gradient(mean, self.grid.cell_size_m)
        parts = [masked_gradient(layer, self.grid.cell_size_m) for layer in mean]
        return np.stack([p[0] for p in parts]), np.stack([p[1] for p in parts])

    def _cached_mean(self) -> np.ndarray:
        return self._cached("mean", lambda: self._cells.to_grid(self._mean_state()))

    def _mean_state(self) -> np.ndarray:
        """The posterior mean per state cell (the GP may bound it, see ``GridGP``)."""
        return self._posterior.mean

    def total_variance_c2(self) -> float:
        """Sum of the posterior variance over the sea cells, C^2."""
        return float(np.maximum(self._posterior.var, 0.0).sum())

    def variance_reduction_grid(self, noise_var_c2: float) -> np.ndarray:
        """Per cell: total variance (C^2, summed over sea cells) one observation there with this
        noise variance would remove, ``sum_k S_ki^2 / (S_ii + noise)``. NaN on land. Exact."""
        r = finite_number("noise_var_c2", noise_var_c2)
        if r < 0:
            raise ValueError(f"noise_var_c2 must be >= 0, got {r}")
        return self._cells.to_grid(reductions.cell_variance_reduction(self._posterior, r))

    def sd_reduction_grid(self, noise_var_c2: float, chunk_rows: int = 256) -> np.ndarray:
        """Per cell: summed posterior sd (C, over sea cells) one observation there with this
        noise variance would remove, ``sum_k sd_k - sqrt(sd_k^2 - S_ki^2 / (S_ii + noise))``.
        The expected absolute error of a Gaussian is proportional to its sd, so this is the
        single-observation gain in map MAE. NaN on land. Exact."""
        r = finite_number("noise_var_c2", noise_var_c2)
        if r < 0:
            raise ValueError(f"noise_var_c2 must be >= 0, got {r}")
        return self._cached(f"sdred{r!r}", lambda: self._cells.to_grid(
            reductions.cell_sd_reduction(self._posterior, r, chunk_rows))).copy()

    def _path_indices(self, paths: Sequence[Path], noise_var_c2: float
                      ) -> tuple[float, list[np.ndarray]]:
        """Checked noise and each path's state indices (its cells at its layers, default
        layer 0)."""
        r = finite_number("noise_var_c2", noise_var_c2)
        if r <= 0:
            raise ValueError(f"noise_var_c2 must be > 0, got {r}")
        return r, [self._cells.state_indices(cells, layers) for cells, layers in paths]

    def path_sd_reduction(self, cells: Sequence[Cell], noise_var_c2: float,
                          layers: Sequence[int] | None = None) -> float:
        """Summed posterior sd (C) removed by observing every cell of ``cells`` (at the
        matching depth layers of ``layers``; default layer 0) jointly with this noise variance:
        ``sum_k sd_k - sqrt(sd_k^2 - [S_kP (S_PP + R)^-1 S_Pk])``. The model is not changed."""
        return self.path_sd_reductions([(cells, layers)], noise_var_c2)[0]

    def path_variance_reduction(self, cells: Sequence[Cell], noise_var_c2: float,
                                layers: Sequence[int] | None = None) -> float:
        """Total variance (C^2) removed by observing every cell of ``cells`` (at ``layers``,
        default layer 0; repeats count again) with this noise variance, jointly:
        ``tr((S_PP + R)^-1 S_P: S_:P)``. The model is not changed."""
        return self.path_variance_reductions([(cells, layers)], noise_var_c2)[0]

    def path_prefixes(self) -> reductions.PathPrefixes:
        """Joint reductions of paths grown leg by leg, sharing each base path's work
        (:class:`~auvsampler.gp.reductions.PathPrefixes`), kept until the map next changes: a
        planner scoring many extensions of the same plans in one decision reads them here.
        Its ``variance(base, legs, noise)`` / ``sd(base, legs, noise)`` take state indices
        (:meth:`path_state_indices`); ``[i][j]`` equals :meth:`path_variance_reduction` /
        :meth:`path_sd_reduction` of the base and ``legs[i][:j + 1]`` to round-off."""
        if PATH_PREFIXES not in self._cache:
            self._cache[PATH_PREFIXES] = reductions.PathPrefixes(self._posterior)
        return self._cache[PATH_PREFIXES]  # type: ignore[return-value]

    def path_state_indices(self, paths: Sequence[Path], noise_var_c2: float
                           ) -> tuple[float, list[np.ndarray]]:
        """The checked noise variance and each ``(cells, layers)`` path's state indices (for
        :meth:`path_prefixes`)."""
        return self._path_indices(paths, noise_var_c2)

    def path_sd_reductions(self, paths: Sequence[Path], noise_var_c2: float) -> list[float]:
        """:meth:`path_sd_reduction` of each ``(cells, layers)`` path, computed together
        (the covariance of the cells of all of them read once)."""
        r, idx = self._path_indices(paths, noise_var_c2)
        return reductions.path_sd_reductions(self._posterior, idx, r)

    def path_variance_reductions(self, paths: Sequence[Path], noise_var_c2: float
                                 ) -> list[float]:
        """:meth:`path_variance_reduction` of each ``(cells, layers)`` path, computed together
        (the covariance of the cells of all of them read once)."""
        r, idx = self._path_indices(paths, noise_var_c2)
        return reductions.path_variance_reductions(self._posterior, idx, r)
