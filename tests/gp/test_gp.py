"""The grid GP: exactness against the batch posterior, ids, land, outputs, ageing."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist
from scipy.stats import multivariate_normal

from auvsampler.gp import ExponentialKernel, GridGP, Matern32Kernel
from auvsampler.gp.kernels import MATERN32_RANGE_FACTOR
from auvsampler.grid import MissionGrid
from auvsampler.model import FieldModel, Observation

BACKENDS = ["dense", "factor"]
KERNELS = [ExponentialKernel(0.04, 1_400.0), Matern32Kernel(0.03, 1_800.0)]
LAND = [(0, 0), (0, 1), (1, 0), (6, 4), (11, 9)]


@pytest.fixture
def grid() -> MissionGrid:
    land = np.zeros((12, 10), bool)
    for c in LAND:
        land[c] = True
    return MissionGrid(63.45, 7.5, 12, 10, 200.0, land)


def prior(grid: MissionGrid) -> np.ndarray:
    ix, iy = np.indices(grid.shape)
    p = 7.5 + 0.01 * ix - 0.02 * iy + 0.05 * np.sin(ix * iy / 7.0)
    p[grid.land] = np.nan
    return p


def random_obs(grid: MissionGrid, n: int, seed: int = 0, prefix: str = "s") -> list[Observation]:
    rng = np.random.default_rng(seed)
    sea = np.argwhere(grid.ocean)
    out = []
    for i in range(n):
        cell = tuple(int(v) for v in sea[rng.integers(len(sea))])
        out.append(
            Observation(cell, 7.5 + rng.normal(0, 0.2), 1e-4 * (1 + rng.random()), f"{prefix}{i}",
                        float(i), "test")
        )
    # a cell observed three times, with different ids
    out += [Observation((4, 4), 7.9 + 0.01 * k, 2e-4, f"{prefix}r{k}", 100.0 + k) for k in range(3)]
    return out


def batch_posterior(grid, prior_c, kernel, obs):
    """Eqs. 2.2-2.3 of the thesis, written out independently of the package."""
    sea = np.flatnonzero(grid.ocean.ravel())
    coords = grid.cell_coords_m()[sea]
    k = kernel(cdist(coords, coords))
    pos = {int(f): i for i, f in enumerate(sea)}
    o = np.array([pos[grid.flat_index(ob.cell)] for ob in obs])
    r = np.diag([ob.noise_var_c2 for ob in obs])
    y = np.array([ob.value_c for ob in obs])
    mu0 = prior_c.ravel()[sea]
    c = k[np.ix_(o, o)] + r
    mu = mu0 + k[:, o] @ np.linalg.solve(c, y - mu0[o])
    s = k - k[:, o] @ np.linalg.solve(c, k[o, :])
    loglik = multivariate_normal(mu0[o], c).logpdf(y)
    return sea, mu, s, loglik


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("kernel", KERNELS, ids=["exponential", "matern32"])
def test_sequential_equals_batch(grid, backend, kernel):
    obs = random_obs(grid, 30)
    gp = GridGP(grid, prior(grid), kernel, backend=backend)
    for ob in obs[:17]:  # one at a time ...
        assert gp.assimilate([ob]) == 1
    assert gp.assimilate(obs[17:]) == len(obs) - 17  # ... then as a block
    sea, mu, s, loglik = batch_posterior(grid, prior(grid), kernel, obs)
    np.testing.assert_allclose(gp.mean_grid().ravel()[sea], mu, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.covariance_matrix(), s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.sd_grid().ravel()[sea], np.sqrt(np.diag(s)), rtol=0, atol=1e-9)
    assert gp.log_marginal_likelihood() == pytest.approx(loglik, abs=1e-8)
    assert gp.n_observations == len(obs)
    assert [o.sample_id for o in gp.observations] == [o.sample_id for o in obs]


@pytest.mark.parametrize("backend", BACKENDS)
def test_already_assimilated_changes_nothing(grid, backend):
    obs = random_obs(grid, 10)
    gp = GridGP(grid, prior(grid), ExponentialKernel(), backend=backend)
    assert gp.assimilate(obs) == len(obs)
    mean, sd = gp.mean_grid(), gp.sd_grid()
    changed = Observation(obs[0].cell, 99.0, obs[0].noise_var_c2, obs[0].sample_id, 0.0, "peer")
    assert gp.assimilate(obs + [changed]) == 0
    assert np.array_equal(gp.mean_grid(), mean, equal_nan=True)
    assert np.array_equal(gp.sd_grid(), sd, equal_nan=True)
    assert gp.n_observations == len(obs)
    assert gp.has(obs[3].sample_id) and not gp.has("never-seen")
    # a repeated id inside one call is taken once
    fresh = GridGP(grid, prior(grid), ExponentialKernel(), backend=backend)
    assert fresh.assimilate([obs[0], obs[0], obs[1]]) == 2


@pytest.mark.parametrize("backend", BACKENDS)
def test_land_is_not_part_of_the_model(grid, backend):
    gp = GridGP(grid, prior(grid), ExponentialKernel(), backend=backend)
    gp.assimilate(random_obs(grid, 5))
    outputs = [gp.mean_grid(), gp.sd_grid(), *gp.gradient_grid(), gp.variance_reduction_grid(1e-4)]
    for out in outputs:
        assert out.shape == grid.shape
        assert np.isnan(out[grid.land]).all()
        assert np.isfinite(out[grid.ocean]).all()
    assert gp.n_sea_cells == grid.n_cells - len(LAND)


@pytest.mark.parametrize(
    ("cell", "match"),
    [((6, 4), "land"), ((12, 0), "outside"), ((-1, 3), "outside"), ((2.5, 3), "integers")],
)
def test_bad_cells_raise_and_leave_model_unchanged(grid, cell, match):
    gp = GridGP(grid, prior(grid), ExponentialKernel())
    good = Observation((3, 3), 7.6, 1e-4, "good", 0.0)
    bad = Observation(cell, 7.6, 1e-4, "bad", 0.0)
    with pytest.raises(ValueError, match=match) as info:
        gp.assimilate([good, bad])
    assert "'bad'" in str(info.value)
    assert gp.n_observations == 0 and not gp.has("good")
    with pytest.raises(ValueError, match=match):
        gp.path_variance_reduction([(3, 3), cell], 1e-4)


@pytest.mark.parametrize(
    ("obs", "match"),
    [
        (Observation((3, 3), float("nan"), 1e-4, "a", 0.0), "value_c must be finite"),
        (Observation((3, 3), 7.0, 0.0, "a", 0.0), "noise_var_c2 must be > 0"),
        (Observation((3, 3), 7.0, -1e-4, "a", 0.0), "noise_var_c2 must be > 0"),
        (Observation((3, 3), 7.0, 1e-4, "", 0.0), "sample_id"),
        (Observation((3, 3), 7.0, 1e-4, "a", float("inf")), "time_s must be finite"),
    ],
)
def test_bad_observations_raise(grid, obs, match):
    gp = GridGP(grid, prior(grid), ExponentialKernel())
    with pytest.raises(ValueError, match=match):
        gp.assimilate([obs])
    with pytest.raises(ValueError, match="Observation"):
        gp.assimilate([("not", "an observation")])


def test_prior_mean_validation(grid):
    with pytest.raises(ValueError, match="shape"):
        GridGP(grid, np.zeros((10, 12)), ExponentialKernel())
    bad = prior(grid)
    bad[5, 5] = np.nan
    with pytest.raises(ValueError, match=r"not finite on 1 sea cell.*\(5, 5\)"):
        GridGP(grid, bad, ExponentialKernel())
    flat = GridGP(grid, 7.25, ExponentialKernel())
    assert np.nanmax(np.abs(flat.mean_grid() - 7.25)) == 0.0
    assert np.isnan(flat.mean_grid()[grid.land]).all()
    with pytest.raises(ValueError, match="backend"):
        GridGP(grid, 7.0, ExponentialKernel(), backend="gpu")
    with pytest.raises(ValueError, match="no sea cells"):
        GridGP(grid.with_land(np.ones(grid.shape, bool)), 7.0, ExponentialKernel())


@pytest.mark.parametrize("kernel", KERNELS, ids=["exponential", "matern32"])
def test_kernels_are_positive_definite(grid, kernel):
    coords = grid.cell_coords_m()
    k = kernel(cdist(coords, coords))
    assert np.linalg.eigvalsh(k).min() > 0
    assert kernel(np.array([0.0]))[0] == pytest.approx(kernel.variance_c2)


def test_practical_range():
    assert ExponentialKernel(1.0, 5_000.0)(np.array(5_000.0)) == pytest.approx(np.exp(-3.0))
    assert Matern32Kernel(1.0, 5_000.0)(np.array(5_000.0)) == pytest.approx(0.05, rel=1e-12)
    assert pytest.approx(4.7439, abs=1e-4) == MATERN32_RANGE_FACTOR
    with pytest.raises(ValueError, match="range_m"):
        Matern32Kernel(1.0, -3.0)
    with pytest.raises(ValueError, match="variance_c2"):
        ExponentialKernel(0.0, 1.0)


def test_gradient(grid):
    ix, iy = np.indices(grid.shape)
    linear = 7.0 + 0.3 * ix - 0.1 * iy
    gp = GridGP(grid, linear, ExponentialKernel())
    gx, gy = gp.gradient_grid()  # exact for a linear field, one-sided next to land too
    np.testing.assert_allclose(gx[grid.ocean], 0.3 / 200.0, rtol=1e-12)
    np.testing.assert_allclose(gy[grid.ocean], -0.1 / 200.0, rtol=1e-12)
    # on an all-sea grid it is numpy.gradient of the mean, also after observations
    sea_grid = grid.with_land(np.zeros(grid.shape, bool))
    gp = GridGP(sea_grid, prior(sea_grid), ExponentialKernel(0.04, 1_400.0))
    gp.assimilate(random_obs(sea_grid, 8))
    ex, ey = np.gradient(gp.mean_grid(), 200.0)
    gx, gy = gp.gradient_grid()
    np.testing.assert_allclose(gx, ex, rtol=0, atol=1e-15)
    np.testing.assert_allclose(gy, ey, rtol=0, atol=1e-15)


def brute_force_reduction(gp: GridGP, cell, noise_var_c2: float) -> float:
    trial = gp.copy()
    trial.assimilate([Observation(cell, 0.0, noise_var_c2, "trial", 0.0)])
    return gp.total_variance_c2() - trial.total_variance_c2()


@pytest.mark.parametrize("backend", BACKENDS)
def test_variance_reduction_grid_matches_brute_force(grid, backend):
    gp = GridGP(grid, prior(grid), ExponentialKernel(0.04, 1_400.0), backend=backend)
    gp.assimilate(random_obs(grid, 12))
    for noise in (1e-4, 0.02):
        red = gp.variance_reduction_grid(noise)
        expect = np.full(grid.shape, np.nan)
        for cell in np.argwhere(grid.ocean):
            expect[tuple(cell)] = brute_force_reduction(gp, tuple(int(c) for c in cell), noise)
        np.testing.assert_allclose(red, expect, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="noise_var_c2"):
        gp.variance_reduction_grid(-1.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_path_variance_reduction_matches_assimilating_on_a_copy(grid, backend):
    gp = GridGP(grid, prior(grid), Matern32Kernel(0.04, 2_000.0), backend=backend)
    gp.assimilate(random_obs(grid, 6))
    path = [(2, 2), (3, 2), (4, 3), (4, 3), (11, 0)]
    before_sd = gp.sd_grid()
    got = gp.path_variance_reduction(path, 5e-4)
    assert np.array_equal(gp.sd_grid(), before_sd, equal_nan=True)  # model untouched
    trial = gp.copy()
    trial.assimilate([Observation(c, 7.0, 5e-4, f"p{i}", 0.0) for i, c in enumerate(path)])
    assert got == pytest.approx(gp.total_variance_c2() - trial.total_variance_c2(), rel=1e-10)
    assert gp.path_variance_reduction([], 5e-4) == 0.0
    one = gp.path_variance_reduction([(5, 5)], 5e-4)
    assert one == pytest.approx(gp.variance_reduction_grid(5e-4)[5, 5], rel=1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_copy_is_independent(grid, backend):
    gp = GridGP(grid, prior(grid), ExponentialKernel(), backend=backend)
    gp.assimilate(random_obs(grid, 5))
    twin = gp.copy()
    mean = gp.mean_grid()
    twin.assimilate(random_obs(grid, 5, seed=1, prefix="t"))
    assert np.array_equal(gp.mean_grid(), mean, equal_nan=True)
    assert gp.n_observations == 8 and twin.n_observations == 16
    assert not gp.has("t0") and twin.has("t0")


def test_outputs_are_copies(grid):
    gp = GridGP(grid, prior(grid), ExponentialKernel())
    m = gp.mean_grid()
    m[:] = 0.0  # a planner masking visited cells must not corrupt the model
    assert np.nanmin(gp.mean_grid()) > 7.0


def test_implements_field_model(grid):
    assert isinstance(GridGP(grid, 7.0, ExponentialKernel()), FieldModel)


# -- ageing ------------------------------------------------------------------------------------
def test_ageing_is_off_by_default(grid):
    obs = random_obs(grid, 8)
    gp = GridGP(grid, prior(grid), ExponentialKernel())
    assert gp.ageing_rate_c2_per_s is None
    gp.assimilate(obs)
    mean, sd = gp.mean_grid(), gp.sd_grid()
    gp.set_time(1e6)
    assert gp.time_s == 1e6
    assert np.array_equal(gp.mean_grid(), mean, equal_nan=True)
    assert np.array_equal(gp.sd_grid(), sd, equal_nan=True)
    np.testing.assert_array_equal(gp.effective_noise_var_c2(), [o.noise_var_c2 for o in obs])


@pytest.mark.parametrize("backend", BACKENDS)
def test_ageing_makes_older_data_count_less(grid, backend):
    rate = 1e-6
    old = Observation((5, 5), 8.0, 1e-4, "old", 0.0)
    new = Observation((5, 5), 7.0, 1e-4, "new", 900.0)
    gp = GridGP(grid, 7.5, ExponentialKernel(), backend=backend, ageing_rate_c2_per_s=rate)
    gp.assimilate([old, new])
    assert gp.mean_grid()[5, 5] == pytest.approx(7.5, abs=1e-3)  # no time set: equal weights
    gp.set_time(1_000.0)
    np.testing.assert_allclose(gp.effective_noise_var_c2(), [1e-4 + 1e-3, 1e-4 + 1e-4])
    assert gp.mean_grid()[5, 5] < 7.3  # the newer value dominates
    sd_then = gp.sd_grid()[5, 5]
    gp.set_time(10_000.0)
    assert gp.sd_grid()[5, 5] > sd_then  # both have aged: less certain
    # exactly the model with the aged noise variances
    aged = [
        Observation(o.cell, o.value_c, o.noise_var_c2 + rate * (10_000.0 - o.time_s), o.sample_id,
                    o.time_s)
        for o in (old, new)
    ]
    ref = GridGP(grid, 7.5, ExponentialKernel(), backend=backend)
    ref.assimilate(aged)
    np.testing.assert_allclose(gp.mean_grid(), ref.mean_grid(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(gp.sd_grid(), ref.sd_grid(), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="ageing_rate_c2_per_s"):
        GridGP(grid, 7.5, ExponentialKernel(), ageing_rate_c2_per_s=-1.0)
