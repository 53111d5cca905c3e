"""Small field models for the planner tests (the parts of ``auvsampler.model.FieldModel`` they use).

- :class:`TableModel`: mean and sd given as arrays; the gradient is ``numpy.gradient`` of the
  mean per metre; the variance reduction of a cell is its variance (cells independent). Known
  answers are easy to set up with it.
- :class:`DenseGP`: an exact dense GP (exponential kernel of distance in metres) with the
  textbook posterior; every quantity is computed the slow, obvious way.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from auvsampler.grid import Cell, MissionGrid


def small_grid(nx: int = 10, ny: int = 8, cell_size_m: float = 200.0,
               land: np.ndarray | None = None) -> MissionGrid:
    return MissionGrid(63.5, 7.5, nx, ny, cell_size_m, land)


class TableModel:
    """Mean and sd from arrays; independent cells."""

    def __init__(self, grid: MissionGrid, mean_c: np.ndarray, sd_c: np.ndarray | float = 0.2,
                 gradient: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.grid = grid
        self.mean = np.where(grid.land, np.nan, np.asarray(mean_c, float))
        self.sd = np.where(grid.land, np.nan, np.broadcast_to(np.asarray(sd_c, float),
                                                               grid.shape))
        self.gradient = gradient

    def mean_grid(self) -> np.ndarray:
        return self.mean.copy()

    def sd_grid(self) -> np.ndarray:
        return self.sd.copy()

    def gradient_grid(self) -> tuple[np.ndarray, np.ndarray]:
        if self.gradient is not None:
            return self.gradient
        g_ix, g_iy = np.gradient(np.nan_to_num(self.mean), self.grid.cell_size_m)
        return np.where(self.grid.land, np.nan, g_ix), np.where(self.grid.land, np.nan, g_iy)

    def variance_reduction_grid(self, noise_var_c2: float) -> np.ndarray:
        var = self.sd**2
        return var * var / (var + noise_var_c2)

    def path_variance_reduction(self, cells: Sequence[Cell], noise_var_c2: float) -> float:
        vr = self.variance_reduction_grid(noise_var_c2)
        return float(sum(vr[c] for c in set(cells)))


class DenseGP:
    """Exact GP: prior mean per cell, sigma^2 exp(-3 d / range_m), Gaussian noise."""

    def __init__(self, grid: MissionGrid, prior_mean_c: np.ndarray | float = 0.0,
                 variance_c2: float = 0.04, range_m: float = 2000.0) -> None:
        self.grid = grid
        self.sea = np.flatnonzero(grid.ocean.reshape(-1))
        xy = grid.cell_coords_m()[self.sea]
        d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
        self.prior_cov = variance_c2 * np.exp(-3.0 * d / range_m)
        prior = np.broadcast_to(np.asarray(prior_mean_c, float), grid.shape).reshape(-1)
        self.prior_mean = prior[self.sea].copy()
        self.obs_index: list[int] = []
        self.obs_value: list[float] = []
        self.obs_noise: list[float] = []
        self._refresh()

    def _pos(self, cell: Cell) -> int:
        return int(np.searchsorted(self.sea, self.grid.flat_index(cell)))

    def observe(self, cell: Cell, value_c: float, noise_var_c2: float = 2.5e-5) -> None:
        self.obs_index.append(self._pos(cell))
        self.obs_value.append(float(value_c))
        self.obs_noise.append(float(noise_var_c2))
        self._refresh()

    def _refresh(self) -> None:
        if not self.obs_index:
            self.mean = self.prior_mean.copy()
            self.cov = self.prior_cov.copy()
            return
        idx = np.array(self.obs_index)
        k_xo = self.prior_cov[:, idx]
        k_oo = self.prior_cov[np.ix_(idx, idx)] + np.diag(self.obs_noise)
        gain = np.linalg.solve(k_oo, k_xo.T).T
        self.mean = self.prior_mean + gain @ (np.array(self.obs_value) - self.prior_mean[idx])
        self.cov = self.prior_cov - gain @ k_xo.T

    def _to_grid(self, values: np.ndarray) -> np.ndarray:
        out = np.full(self.grid.n_cells, np.nan)
        out[self.sea] = values
        return out.reshape(self.grid.shape)

    def mean_grid(self) -> np.ndarray:
        return self._to_grid(self.mean)

    def sd_grid(self) -> np.ndarray:
        return self._to_grid(np.sqrt(np.clip(np.diag(self.cov), 0.0, None)))

    def gradient_grid(self) -> tuple[np.ndarray, np.ndarray]:
        g_ix, g_iy = np.gradient(np.nan_to_num(self.mean_grid()), self.grid.cell_size_m)
        return np.where(self.grid.land, np.nan, g_ix), np.where(self.grid.land, np.nan, g_iy)

    def variance_reduction_grid(self, noise_var_c2: float) -> np.ndarray:
        col_sq = (self.cov**2).sum(axis=0)
        return self._to_grid(col_sq / (np.diag(self.cov) + noise_var_c2))

    def path_variance_reduction(self, cells: Sequence[Cell], noise_var_c2: float) -> float:
        idx = [self._pos(c) for c in dict.fromkeys(cells)]
        if not idx:
            return 0.0
        s_xp = self.cov[:, idx]
        s_pp = self.cov[np.ix_(idx, idx)] + noise_var_c2 * np.eye(len(idx))
        return float(np.trace(s_xp @ np.linalg.solve(s_pp, s_xp.T)))


def assert_valid_path(grid: MissionGrid, start: Cell, path: list[Cell]) -> None:
    """Consecutive neighbours, inside the grid, on sea, no corner cut past land."""
    prev = start
    for cell in path:
        assert grid.contains(cell), cell
        assert not grid.land[cell], cell
        dx, dy = cell[0] - prev[0], cell[1] - prev[1]
        assert max(abs(dx), abs(dy)) == 1, (prev, cell)
        if dx and dy:
            assert not grid.land[prev[0] + dx, prev[1]] and not grid.land[prev[0], prev[1] + dy]
        prev = cell
