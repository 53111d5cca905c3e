"""The grid GP on a volume of depth layers: separable covariance, per-layer land, shapes."""

from __future__ import annotations

import numpy as np
import pytest

from auvsampler.gp import GridGP
from auvsampler.gp.kernels import Matern32Kernel
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation

DEPTHS_M = (0.5, 2.0, 6.0)


def small_volume() -> MissionGrid:
    """3 layers x 6 x 5 cells, land growing with depth (irregular layer spacing)."""
    land = np.zeros((3, 6, 5), bool)
    land[:, 0, 0] = True
    land[1:, 5, :2] = True
    land[2, :, 4] = True
    return MissionGrid(59.4, 10.6, 6, 5, 300.0, depths_m=DEPTHS_M, layer_land=land)


def observations(grid: MissionGrid, n: int, seed: int = 1) -> list[Observation]:
    rng = np.random.default_rng(seed)
    sea = np.argwhere(grid.layer_ocean)
    picks = sea[rng.integers(0, len(sea), n)]
    return [Observation((int(ix), int(iy)), float(rng.normal(10.0, 0.3)), 1e-3, f"o{i}",
                        float(i), layer=int(k)) for i, (k, ix, iy) in enumerate(picks)]


def brute_force(grid: MissionGrid, kernel: Matern32Kernel, vertical_range_m: float,
                amplitude: np.ndarray, prior: np.ndarray, obs: list[Observation]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Posterior mean, variance and variance reduction from the full covariance, by definition."""
    cells = np.argwhere(grid.layer_ocean)  # (k, ix, iy) in state order
    z = np.asarray(grid.depths_m)[cells[:, 0]]
    d = grid.cell_size_m * np.hypot(cells[:, 1, None] - cells[None, :, 1],
                                    cells[:, 2, None] - cells[None, :, 2])
    rho_v = Matern32Kernel(1.0, vertical_range_m)(np.abs(z[:, None] - z[None, :]))
    a = amplitude[cells[:, 1], cells[:, 2]]
    k = a[:, None] * a[None, :] * kernel(d) * rho_v
    where = {tuple(c): i for i, c in enumerate(cells)}
    o = np.array([where[(ob.layer, *ob.cell)] for ob in obs])
    y = np.array([ob.value_c for ob in obs])
    r = np.diag([ob.noise_var_c2 for ob in obs])
    mu0 = prior[grid.layer_ocean]
    gain = np.linalg.solve(k[np.ix_(o, o)] + r, k[o])
    mean = mu0 + gain.T @ (y - mu0[o])
    s = k - k[:, o] @ gain
    red = (s * s).sum(axis=0) / (np.diag(s) + 1e-3)
    return mean, np.diag(s), red


@pytest.mark.parametrize("backend", ["factor", "dense"])
def test_volume_posterior_equals_brute_force(backend: str) -> None:
    grid = small_volume()
    kernel = Matern32Kernel(0.05, 1200.0)
    rng = np.random.default_rng(0)
    amplitude = np.exp(0.3 * rng.normal(size=grid.shape))
    prior = 10.0 + 0.1 * rng.normal(size=grid.volume_shape)
    obs = observations(grid, 40)
    gp = GridGP(grid, prior, kernel, backend=backend, amplitude=amplitude,
                vertical_range_m=3.0)
    assert gp.backend == backend
    for ob in obs[:25]:
        gp.assimilate([ob])
    gp.assimilate(obs[25:])
    mean, var, red = brute_force(grid, kernel, 3.0, amplitude, prior, obs)
    sea = grid.layer_ocean
    assert gp.mean_grid().shape == grid.volume_shape
    np.testing.assert_allclose(gp.mean_grid()[sea], mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.variance_grid()[sea], var, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.variance_reduction_grid(1e-3)[sea], red, rtol=0, atol=1e-9)
    for out in (gp.mean_grid(), gp.sd_grid(), gp.variance_reduction_grid(1e-3),
                gp.sd_reduction_grid(1e-3), *gp.gradient_grid()):
        assert out.shape == grid.volume_shape
        assert np.isnan(out[~sea]).all() and np.isfinite(out[sea]).all()
