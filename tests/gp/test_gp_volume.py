"""The grid GP on a volume of depth layers: separable covariance, per-layer land, shapes."""

from __future__ import annotations

import numpy as np
import pytest

from auvsampler.gp import GridGP, volume_backend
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
                ) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and covariance of the volume's sea cells, by definition."""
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
    return mean, s


def _products(way: str, monkeypatch) -> str:
    """The backend of ``way``: the factor backend with its products by the held factor rows
    (``factor``, as on a small grid), by the coefficients and convolutions (``coefficients``),
    or with no rows held at all (``no-rows``, as with many observations), or ``dense``."""
    if way == "coefficients":
        monkeypatch.setattr(volume_backend, "CONVOLUTION_COST_ROWS", 0)
    elif way == "no-rows":  # and L^-1 in merged bands of five rows and more
        monkeypatch.setattr(volume_backend, "ROW_BUDGET_BYTES", 0)
        monkeypatch.setattr(volume_backend, "BAND_ROWS", 5)
    return "dense" if way == "dense" else "factor"


@pytest.mark.parametrize("way", ["factor", "coefficients", "no-rows", "dense"])
def test_volume_posterior_equals_brute_force(way: str, monkeypatch) -> None:
    backend = _products(way, monkeypatch)
    grid = small_volume()
    kernel = Matern32Kernel(0.05, 1200.0)
    rng = np.random.default_rng(0)
    amplitude = np.exp(0.3 * rng.normal(size=grid.shape))
    prior = 10.0 + 0.1 * rng.normal(size=grid.volume_shape)
    obs = observations(grid, 40)
    gp = GridGP(grid, prior, kernel, backend=backend, amplitude=amplitude,
                vertical_range_m=3.0)
    assert gp.backend == backend
    for ob in obs[:10]:  # a read after each: the factor backend's one-pass update
        gp.assimilate([ob])
        gp.variance_reduction_grid(1e-3)
    gp.assimilate(obs[10:14])
    gp.variance_reduction_grid(1e-3)
    for ob in obs[14:25]:
        gp.assimilate([ob])
    gp.assimilate(obs[25:])
    copy = gp.copy()  # a copy updates without the volume's extra factors, to the same posterior
    extra = Observation((3, 1), 10.2, 1e-3, "extra", 0.0, layer=1)
    copy.assimilate([extra])
    gp.assimilate([extra])
    np.testing.assert_allclose(copy.variance_reduction_grid(1e-3), gp.variance_reduction_grid(1e-3),
                               rtol=0, atol=1e-9)
    obs = [*obs, extra]
    mean, s = brute_force(grid, kernel, 3.0, amplitude, prior, obs)
    var = np.diag(s)
    red = (s * s).sum(axis=0) / (var + 1e-3)
    sea = grid.layer_ocean
    assert gp.mean_grid().shape == grid.volume_shape
    np.testing.assert_allclose(gp.mean_grid()[sea], mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.variance_grid()[sea], var, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.variance_reduction_grid(1e-3)[sea], red, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.covariance_matrix(), s, rtol=0, atol=1e-9)
    sd = np.sqrt(var)
    left = np.sqrt(np.maximum(var[None, :] - s * s / (var[:, None] + 1e-3), 0.0))
    np.testing.assert_allclose(gp.sd_reduction_grid(1e-3)[sea], (sd[None, :] - left).sum(axis=1),
                               rtol=0, atol=1e-9)
    cells, layers = [(1, 1), (1, 2), (3, 3)], [0, 2, 1]
    where = {tuple(c): i for i, c in enumerate(np.argwhere(sea))}
    p = [where[(k, *c)] for c, k in zip(cells, layers, strict=True)]
    s_pp = s[np.ix_(p, p)] + 1e-3 * np.eye(3)
    want = np.trace(np.linalg.solve(s_pp, s[p] @ s[p].T))
    assert gp.path_variance_reduction(cells, 1e-3, layers) == pytest.approx(want, abs=1e-9)
    with pytest.raises(ValueError, match="land at layer 2"):
        gp.path_variance_reduction([(2, 4)], 1e-3, [2])
    for out in (gp.mean_grid(), gp.sd_grid(), gp.variance_reduction_grid(1e-3),
                gp.sd_reduction_grid(1e-3), *gp.gradient_grid()):
        assert out.shape == grid.volume_shape
        assert np.isnan(out[~sea]).all() and np.isfinite(out[sea]).all()


def draws(grid: MissionGrid, kernel: Matern32Kernel, vertical_range_m: float, n: int,
          seed: int) -> np.ndarray:
    """``n`` draws of the zero-mean volume prior, ``(n, n_layers, nx, ny)``, NaN on land."""
    gp = GridGP(grid, 0.0, kernel, backend="dense", vertical_range_m=vertical_range_m)
    cov = gp.covariance_matrix()
    chol = np.linalg.cholesky(cov + 1e-10 * np.eye(len(cov)))
    white = np.random.default_rng(seed).normal(size=(n, len(cov)))
    out = np.full((n, *grid.volume_shape), np.nan)
    out[:, grid.layer_ocean] = white @ chol.T
    return out


def test_layers_correlate_per_vertical_range() -> None:
    grid = small_volume()
    kernel = Matern32Kernel(0.05, 1200.0)
    obs = Observation((2, 2), 11.0, 1e-4, "a", 0.0, layer=0)
    moved = []
    for vertical_range_m in (1.0, 4.0, 20.0):
        gp = GridGP(grid, 10.0, kernel, vertical_range_m=vertical_range_m)
        gp.assimilate([obs])
        mean = gp.mean_grid()
        assert mean[0, 2, 2] == pytest.approx(11.0, abs=0.01)
        moved.append(mean[1, 2, 2] - 10.0)
        assert abs(mean[2, 2, 2] - 10.0) < moved[-1]  # the deeper layer moves less
    assert 0 < moved[0] < moved[1] < moved[2] < 1.0


def test_land_per_layer_and_bad_layers_refused() -> None:
    grid = small_volume()
    gp = GridGP(grid, 10.0, Matern32Kernel(0.05, 1200.0), vertical_range_m=3.0)
    gp.assimilate([Observation((5, 0), 10.5, 1e-3, "sea", 0.0, layer=0)])
    before = (gp.mean_grid(), gp.n_observations)
    bad = [Observation((5, 0), 10.5, 1e-3, "land", 0.0, layer=1),  # land at layer 1 only
           Observation((2, 4), 10.5, 1e-3, "deep", 0.0, layer=2),
           Observation((2, 2), 10.5, 1e-3, "none", 0.0, layer=3),
           Observation((2, 2), 10.5, 1e-3, "neg", 0.0, layer=-1)]
    for ob in bad:
        with pytest.raises(ValueError, match=f"observation '{ob.sample_id}'.*layer"):
            gp.assimilate([Observation((1, 1), 10.0, 1e-3, "ok", 0.0, layer=1), ob])
    assert gp.n_observations == before[1] and not gp.has("ok")
    np.testing.assert_array_equal(gp.mean_grid(), before[0])
    assert np.isnan(gp.mean_grid()[1, 5, 0]) and np.isfinite(gp.mean_grid()[0, 5, 0])
    surface = GridGP(grid, 10.0, Matern32Kernel(0.05, 1200.0))  # no vertical range: layer 0
    assert surface.mean_grid().shape == grid.shape
    with pytest.raises(ValueError, match="one depth layer"):
        surface.assimilate([Observation((1, 1), 10.0, 1e-3, "ok", 0.0, layer=1)])
    with pytest.raises(ValueError, match=r"\(n_layers, nx, ny\)"):
        GridGP(grid, np.zeros(grid.shape), Matern32Kernel(0.05, 1200.0), vertical_range_m=3.0)


def test_one_layer_grid_unchanged() -> None:
    """A one-layer grid keeps (nx, ny) outputs, and equals the same grid without depths."""
    land = np.zeros((6, 5), bool)
    land[0, 0] = True
    plain = MissionGrid(59.4, 10.6, 6, 5, 300.0, land)
    one = MissionGrid(59.4, 10.6, 6, 5, 300.0, land, depths_m=(3.0,))
    kernel = Matern32Kernel(0.05, 1200.0)
    obs = [Observation((i % 6, 1 + i % 4), 10.0 + 0.1 * i, 1e-3, f"o{i}", 0.0) for i in range(9)]
    maps = []
    for grid in (plain, one):
        gp = GridGP(grid, 10.0, kernel, vertical_range_m=7.0)
        for ob in obs:
            gp.assimilate([ob])
        assert gp.backend == "dense"
        maps.append([gp.mean_grid(), gp.sd_grid(), gp.variance_reduction_grid(1e-3)])
        assert all(m.shape == grid.shape for m in maps[-1])
        with pytest.raises(ValueError, match="one depth layer"):
            gp.assimilate([Observation((2, 2), 10.0, 1e-3, "x", 0.0, layer=1)])
    for a, b in zip(*maps, strict=True):
        np.testing.assert_array_equal(a, b)


def test_premission_fit_estimates_vertical_range() -> None:
    from auvsampler.gp.online import premission_hyperparameters

    grid = MissionGrid(59.4, 10.6, 12, 12, 300.0, depths_m=(0.5, 2.0, 5.0, 10.0, 16.0))
    kernel = Matern32Kernel(0.02, 2500.0)
    steps = 12.0 + draws(grid, kernel, 8.0, 12, seed=3)
    start = premission_hyperparameters(grid, steps, "matern32", None, 1e-8, max_points=400)
    assert 4.0 < start.vertical_range_m < 16.0
    assert 1500.0 < start.range_m < 4500.0


def test_refit_learns_vertical_range() -> None:
    from auvsampler.gp.online import LearningGP
    from auvsampler.gp.online_fit import Hyperparameters

    grid = MissionGrid(59.4, 10.6, 12, 12, 300.0, depths_m=(0.5, 2.0, 5.0, 10.0, 16.0))
    kernel = Matern32Kernel(0.02, 2500.0)
    truth = 12.0 + draws(grid, kernel, 8.0, 1, seed=4)[0]
    start = Hyperparameters(0.02, 2500.0, 1e-6, vertical_range_m=2.0)
    model = LearningGP(grid, np.full(grid.volume_shape, 12.0), "matern32", start)
    rng = np.random.default_rng(5)
    cells = np.argwhere(grid.layer_ocean)[rng.permutation(grid.layer_ocean.sum())[:200]]
    for i, (k, ix, iy) in enumerate(cells):
        model.assimilate([Observation((int(ix), int(iy)), float(truth[k, ix, iy]), 1e-6,
                                      f"s{i}", float(i), layer=int(k))])
    assert model.refits and model.parameters.vertical_range_m is not None
    assert 4.0 < model.parameters.vertical_range_m < 16.0
    assert model.mean_grid().shape == grid.volume_shape
    assert "vertical_range_m" in model.parameters.as_dict()
    assert "vertical_range_m" not in Hyperparameters(0.02, 2500.0, 1e-6).as_dict()


def test_config_builds_volume_models() -> None:
    from auvsampler.gp.config import GPConfig
    from auvsampler.gp.model_factory import model_builder, resolve_fit
    from auvsampler.gp.online import LearningGP

    grid = MissionGrid(59.4, 10.6, 8, 7, 300.0, depths_m=(0.5, 2.0, 5.0, 10.0))
    steps = 12.0 + draws(grid, Matern32Kernel(0.02, 2000.0), 6.0, 6, seed=2)
    prior = steps.mean(axis=0)
    with pytest.raises(ValueError, match="gp.vertical_range_m"):
        model_builder(GPConfig(kernel="matern32"), grid, prior, steps)()
    fixed = GPConfig(kernel="matern32", vertical_range_m=6.0)
    assert fixed.to_dict()["vertical_range_m"] == 6.0
    assert "vertical_range_m" not in GPConfig().to_dict()
    gp = model_builder(fixed, grid, prior, steps)()
    assert gp.backend == "factor" and gp.mean_grid().shape == grid.volume_shape
    fitted, result = resolve_fit(GPConfig(kernel="matern32", fit=True), grid, steps,
                                 "model-mean")
    assert result.vertical_range_m == fitted.vertical_range_m
    assert "vertical_range_m" in result.as_dict()
    online = GPConfig(kernel="matern32", learning="online", amplitude="model-spread")
    model = model_builder(online, grid, prior, steps)()
    assert isinstance(model, LearningGP) and model.covariate is not None
    assert model.parameters.vertical_range_m is not None
    assert model.amplitude.shape == grid.shape


def test_volume_convolutions_exact() -> None:
    """The volume's FFT products equal the prior covariance's: ``v K`` and ``diag(K K)``,
    with land varying by layer or the same in every layer."""
    from auvsampler.gp.cells import KernelConvolution, OceanCells
    from auvsampler.gp.vertical import vertical_correlation

    kernel = Matern32Kernel(0.05, 1200.0)
    rng = np.random.default_rng(3)
    equal = MissionGrid(59.4, 10.6, 7, 4, 300.0, depths_m=DEPTHS_M)
    for grid in (small_volume(), equal):
        for amplitude in (None, np.exp(0.3 * rng.normal(size=grid.shape))):
            cells = OceanCells(grid, amplitude, vertical_correlation(kernel, grid.depths_m, 3.0))
            conv = KernelConvolution(cells, kernel)
            k = cells.kernel_matrix(kernel)
            v = rng.normal(size=(13, cells.n))
            np.testing.assert_allclose(conv.apply(v), v @ k, rtol=0, atol=1e-14)
            np.testing.assert_allclose(conv.squared_row_sums(), (k * k).sum(axis=1), rtol=0,
                                       atol=1e-15)


@pytest.mark.parametrize("way", ["factor", "no-rows"])
@pytest.mark.parametrize("noise", [1e-3, 1e-6])
def test_first_read_after_many_observations_exact(noise: float, way: str, monkeypatch) -> None:
    """The reduction first read after many observations (``q`` at once from covariance rows),
    then kept by each update, equals the brute force; repeated cells included."""
    from dataclasses import replace

    _products(way, monkeypatch)

    grid = small_volume()
    kernel = Matern32Kernel(0.05, 1200.0)
    rng = np.random.default_rng(7)
    amplitude = np.exp(0.3 * rng.normal(size=grid.shape))
    prior = 10.0 + 0.1 * rng.normal(size=grid.volume_shape)
    obs = [replace(o, noise_var_c2=noise) for o in observations(grid, 70, seed=2)]
    gp = GridGP(grid, prior, kernel, backend="factor", amplitude=amplitude,
                vertical_range_m=3.0)
    gp.assimilate(obs[:60])
    gp.variance_reduction_grid(noise)
    for ob in obs[60:]:
        gp.assimilate([ob])
        gp.variance_reduction_grid(noise)
    mean, s = brute_force(grid, kernel, 3.0, amplitude, prior, obs)
    sea = grid.layer_ocean
    red = (s * s).sum(axis=0) / (np.diag(s) + noise)
    np.testing.assert_allclose(gp.variance_reduction_grid(noise)[sea], red, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.mean_grid()[sea], mean, rtol=0, atol=1e-9)


def test_volume_refits_slow_down_after_768() -> None:
    """A volume's refits double up to 768 observations and then quadruple."""
    from auvsampler.gp.online import LearningGP
    from auvsampler.gp.online_fit import Hyperparameters

    grid = MissionGrid(59.4, 10.6, 6, 5, 300.0, depths_m=(0.5, 4.0))
    start = Hyperparameters(0.02, 1500.0, 1e-4, vertical_range_m=5.0)
    model = LearningGP(grid, np.full(grid.volume_shape, 12.0), "matern32", start)
    cells = np.argwhere(grid.layer_ocean)
    obs = [Observation((int(ix), int(iy)), 12.0 + 0.1 * np.sin(i), 1e-4, f"s{i}", float(i),
                       layer=int(k)) for i, (k, ix, iy) in enumerate(cells[np.arange(1600)
                                                                             % len(cells)])]
    for lo in range(0, len(obs), 8):
        model.assimilate(obs[lo : lo + 8])
    assert [r.n_observations for r in model.refits] == [24 * 2**i for i in range(6)]


def test_lower_bands_multiply_as_the_triangle_they_hold(monkeypatch) -> None:
    """``L^-1`` kept in bands (merged as they grow, shared by a copy) multiplies as the dense
    lower triangle; a band added to a copy does not reach the original."""
    monkeypatch.setattr(volume_backend, "BAND_ROWS", 6)
    rng = np.random.default_rng(4)
    bands = volume_backend.LowerBands()
    dense = np.zeros((0, 0))
    for k in (1, 3, 2, 4, 1, 7, 2, 2, 5):
        m = dense.shape[0]
        rows = np.tril(rng.normal(size=(k, m + k)), m)
        bands.append(rows)
        grown = np.zeros((m + k, m + k))
        grown[:m, :m] = dense
        grown[m:] = rows
        dense = grown
    x, y = rng.normal(size=(dense.shape[0], 3)), rng.normal(size=(2, dense.shape[0]))
    np.testing.assert_allclose(bands.times(x), dense @ x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(bands.left_times(y), y @ dense, rtol=0, atol=1e-12)
    copy = bands.copy()
    copy.append(rng.normal(size=(2, dense.shape[0] + 2)))
    assert bands.m == dense.shape[0] and copy.m == dense.shape[0] + 2
    np.testing.assert_allclose(bands.times(x), dense @ x, rtol=0, atol=1e-12)
    assert bands.nbytes() < dense.nbytes
