"""The non-stationary amplitude and the GP that learns its hyperparameters online."""

from __future__ import annotations

import numpy as np
import pytest

from auvsampler.agent.core import DecisionCore
from auvsampler.gp import GridGP, Matern32Kernel
from auvsampler.gp.amplitude import amplitude_from_covariate, spread_covariate
from auvsampler.gp.config import GPConfig
from auvsampler.gp.kernels import Matern52Kernel
from auvsampler.gp.model_factory import model_builder
from auvsampler.gp.online import FIRST_REFIT_CELLS, LearningGP
from auvsampler.gp.online_fit import Hyperparameters
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation


def grid_with_land(nx: int = 24, ny: int = 20) -> MissionGrid:
    land = np.zeros((nx, ny), bool)
    land[:4, :3] = True
    return MissionGrid(63.45, 7.5, nx, ny, 200.0, land)


def smooth_field(grid: MissionGrid, seed: int, range_cells: float = 6.0) -> np.ndarray:
    """A smooth random field (sum of a few waves), C, on the grid."""
    rng = np.random.default_rng(seed)
    ix, iy = np.indices(grid.shape)
    out = np.zeros(grid.shape)
    for _ in range(6):
        kx, ky = rng.normal(0, 1.0 / range_cells, 2)
        out += 0.05 * np.cos(kx * ix + ky * iy + rng.uniform(0, 2 * np.pi))
    return out


def test_spread_covariate_is_standardised_and_none_without_spread():
    grid = grid_with_land()
    steps = np.stack([smooth_field(grid, k) for k in range(3)])
    z = spread_covariate(steps, grid.land)
    sea = grid.ocean
    assert z is not None and abs(z[sea].mean()) < 1e-9 and abs(z[sea].std() - 1) < 1e-9
    assert spread_covariate(steps[:1], grid.land) is None
    assert spread_covariate(np.stack([steps[0]] * 3), grid.land) is None


def test_amplitude_has_unit_mean_square_and_follows_the_covariate():
    grid = grid_with_land()
    z = np.linspace(-2, 2, grid.n_cells).reshape(grid.shape)
    a = amplitude_from_covariate(z, 0.5, grid.ocean)
    assert abs(np.mean(a[grid.ocean] ** 2) - 1) < 1e-12
    assert a[grid.ocean].argmax() == z[grid.ocean].argmax()
    assert np.allclose(amplitude_from_covariate(z, 0.0, grid.ocean)[grid.ocean], 1.0)


@pytest.mark.parametrize("kernel", [Matern32Kernel(0.01, 2000.0), Matern52Kernel(0.01, 2000.0)],
                         ids=["matern32", "matern52"])
def test_amplitude_scales_the_prior_covariance_and_backends_agree(kernel):
    grid = grid_with_land()
    amp = amplitude_from_covariate(np.indices(grid.shape)[0] / 10.0 - 1.0, 1.0, grid.ocean)
    dense = GridGP(grid, 7.0, kernel, backend="dense", amplitude=amp)
    factor = GridGP(grid, 7.0, kernel, backend="factor", amplitude=amp)
    stationary = GridGP(grid, 7.0, kernel, backend="dense")
    sea = grid.ocean
    assert np.allclose(dense.variance_grid()[sea], kernel.variance_c2 * amp[sea] ** 2)
    k_stat = stationary.covariance_matrix()
    a = amp.ravel()[grid.ocean_flat_indices]
    assert np.allclose(dense.covariance_matrix(), k_stat * np.outer(a, a))
    rng = np.random.default_rng(1)
    cells = np.argwhere(sea)[rng.choice(sea.sum(), 40, replace=False)]
    obs = [Observation((int(x), int(y)), 7.0 + rng.normal(0, 0.1), 1e-4, f"o{i}", float(i))
           for i, (x, y) in enumerate(cells)]
    dense.assimilate(obs)
    factor.assimilate(obs)
    assert np.allclose(dense.mean_grid()[sea], factor.mean_grid()[sea], atol=1e-10)
    assert np.allclose(dense.sd_grid()[sea], factor.sd_grid()[sea], atol=1e-10)
    assert np.allclose(dense.variance_reduction_grid(1e-4)[sea],
                       factor.variance_reduction_grid(1e-4)[sea], rtol=1e-6, atol=1e-14)


def test_sd_reduction_matches_assimilating_a_copy():
    grid = grid_with_land()
    gp = GridGP(grid, 7.0, Matern32Kernel(0.01, 2000.0))
    path = [(10, 10), (11, 10), (12, 10)]
    after = gp.copy()
    after.assimilate([Observation(c, 7.0, 1e-4, f"p{k}", 0.0) for k, c in enumerate(path)])
    expected = np.nansum(gp.sd_grid()) - np.nansum(after.sd_grid())
    assert gp.path_sd_reduction(path, 1e-4) == pytest.approx(expected, rel=1e-9)
    single = gp.sd_reduction_grid(1e-4)
    one = gp.copy()
    one.assimilate([Observation((5, 7), 7.0, 1e-4, "s", 0.0)])
    assert single[5, 7] == pytest.approx(np.nansum(gp.sd_grid()) - np.nansum(one.sd_grid()),
                                         rel=1e-9)


def line_observations(grid: MissionGrid, truth: np.ndarray, columns: list[int], prefix: str
                      ) -> list[Observation]:
    out = []
    for ix in columns:
        for iy in range(grid.ny):
            if grid.ocean[ix, iy]:
                out.append(Observation((ix, iy), float(truth[ix, iy]), 1e-6,
                                       f"{prefix}/{len(out)}", float(len(out))))
    return out


def make_learning(grid: MissionGrid, start_range_m: float = 1500.0) -> LearningGP:
    start = Hyperparameters(variance_c2=0.005, range_m=start_range_m, noise_var_c2=1e-6)
    return LearningGP(grid, np.full(grid.shape, 7.0), "matern32", start)


def test_learning_gp_refits_on_a_doubling_schedule_and_keeps_every_observation():
    grid = grid_with_land()
    truth = 7.0 + smooth_field(grid, 3)
    gp = make_learning(grid)
    obs = line_observations(grid, truth, [5, 12, 19, 8, 16], "v1")
    for o in obs:
        gp.assimilate([o])
    assert [r.n_observations for r in gp.refits] == [
        n for n in (FIRST_REFIT_CELLS, 2 * FIRST_REFIT_CELLS, 4 * FIRST_REFIT_CELLS)
        if n <= len(obs)
    ]
    assert gp.n_observations == len(obs) and gp.has(obs[0].sample_id)
    assert gp.assimilate(obs[:10]) == 0  # repeats change nothing
    # the model is the GP with the last refit's hyperparameters conditioned on everything
    p = gp.parameters
    ref = GridGP(grid, np.full(grid.shape, 7.0),
                 Matern32Kernel(p.variance_c2, p.range_m), backend="dense")
    ref.assimilate([Observation(o.cell, o.value_c, p.noise_var_c2, o.sample_id, o.time_s)
                    for o in obs])
    assert np.allclose(gp.mean_grid()[grid.ocean], ref.mean_grid()[grid.ocean], atol=1e-9)
    assert np.allclose(gp.sd_grid()[grid.ocean], ref.sd_grid()[grid.ocean], atol=1e-9)


def test_a_refit_whose_rebuild_fails_leaves_the_model_as_it_was(monkeypatch):
    """The refit frees the old model before building the new one; should the new one fail,
    the model is rebuilt as it was (the hyperparameters before, every cell held)."""
    grid = grid_with_land()
    truth = 7.0 + smooth_field(grid, 3)
    obs = line_observations(grid, truth, [5, 12], "v1")[:FIRST_REFIT_CELLS]
    gp = make_learning(grid)
    gp.assimilate(obs[:-1])
    start = gp.parameters
    assimilate, calls = GridGP.assimilate, []

    def failing_rebuild(self, observations):
        calls.append(self)
        if len(calls) == 2:  # the current model takes the cell, then the rebuild fails
            raise ValueError("not positive definite")
        return assimilate(self, observations)

    monkeypatch.setattr(GridGP, "assimilate", failing_rebuild)
    with pytest.raises(ValueError, match="positive definite"):
        gp.assimilate(obs[-1:])
    monkeypatch.undo()
    assert len(calls) == 3 and gp.parameters == start and not gp.refits
    assert gp.n_observations == FIRST_REFIT_CELLS
    ref = GridGP(grid, np.full(grid.shape, 7.0),
                 Matern32Kernel(start.variance_c2, start.range_m))
    ref.assimilate(obs)
    assert np.allclose(gp.mean_grid()[grid.ocean], ref.mean_grid()[grid.ocean], atol=1e-12)
    assert np.allclose(gp.sd_grid()[grid.ocean], ref.sd_grid()[grid.ocean], atol=1e-12)


def test_learning_is_deterministic_and_copies_are_independent():
    grid = grid_with_land()
    truth = 7.0 + smooth_field(grid, 4)
    obs = line_observations(grid, truth, [6, 14], "a")
    one, two = make_learning(grid), make_learning(grid)
    one.assimilate(obs)
    two.assimilate(obs)
    assert one.parameters == two.parameters
    copy = one.copy()
    copy.assimilate(line_observations(grid, truth, [20], "b"))
    assert one.n_observations == len(obs) and copy.n_observations > len(obs)
    assert np.array_equal(one.mean_grid(), two.mean_grid(), equal_nan=True)


def test_a_few_cells_along_one_line_do_not_give_a_huge_range():
    """The failure the weak prior is there for: a straight line of smooth data alone would
    send a maximum-likelihood range to the bound and extrapolate it over the whole area."""
    grid = MissionGrid(63.45, 7.5, 50, 50, 200.0, np.zeros((50, 50), bool))
    ix, iy = np.indices(grid.shape)
    truth = 7.0 + 0.02 * np.sin(iy / 8.0)  # smooth along the line, nothing across it
    gp = make_learning(grid, start_range_m=2000.0)
    obs = [Observation((3, y), float(truth[3, y]), 1e-6, f"l/{y}", float(y))
           for y in range(FIRST_REFIT_CELLS)]
    gp.assimilate(obs)
    assert gp.refits, "the first refit happens at FIRST_REFIT_CELLS observations"
    assert gp.parameters.range_m < 6000.0


def test_learning_recovers_a_larger_variance_from_data():
    grid = grid_with_land(30, 30)
    truth = 7.0 + 6.0 * smooth_field(grid, 5)  # ~0.3 C of variation, far above the start's
    gp = make_learning(grid)
    gp.assimilate(line_observations(grid, truth, list(range(2, 30, 3)), "v"))
    assert gp.parameters.variance_c2 > 0.005 * 3


def test_gp_config_builds_a_learning_model_from_the_steps():
    grid = grid_with_land()
    steps = np.stack([7.0 + smooth_field(grid, k) for k in range(3)])
    prior = steps.mean(axis=0)
    cfg = GPConfig(kernel="matern32", learning="online", amplitude="model-spread")
    make = model_builder(cfg, grid, prior, steps)
    a, b = make(), make()
    assert isinstance(a, LearningGP) and a is not b
    assert a.parameters == b.parameters and a.parameters.beta == 1.0
    assert a.amplitude is not None
    with pytest.raises(ValueError, match="time steps"):
        model_builder(cfg, grid, prior, None)
    with pytest.raises(ValueError, match="gp.learning must be one of"):
        GPConfig(learning="sometimes")


def test_ageing_reaches_the_learning_model_and_the_core_ages_its_map_at_each_decision():
    """``[gp] ageing_rate_c2_per_s`` is applied by the model every mission builds: the core sets
    the map's time at each decision, so old cells count less than new ones."""
    grid = MissionGrid(63.4, 7.5, 12, 10, 200.0)
    rng = np.random.default_rng(3)
    ix, iy = np.meshgrid(np.arange(grid.nx), np.arange(grid.ny), indexing="ij")
    steps = np.stack([7.0 + 0.3 * np.sin((ix + k) / 3.0) + 0.2 * np.cos((iy - k) / 4.0)
                      + 0.001 * rng.standard_normal(grid.shape) for k in range(6)])
    prior = steps.mean(axis=0)

    def core_with(rate):
        config = GPConfig(kernel="matern32", learning="online", ageing_rate_c2_per_s=rate)
        model = model_builder(config, grid, prior, steps)()
        core = DecisionCore(name="v", grid=grid, model=model, planner=None, depth_m=0.5,
                            speed_m_s=1.5, noise_var_c2=1e-4, start_cell=(0, 0),
                            route=[(1, 0), (2, 0), (3, 0)])
        for k, cell in enumerate([(0, 0), (1, 0)]):
            lat, lon = grid.cell_centre_latlon(cell)
            core.add_sample(100.0 * k, lat, lon, 7.3)
        core.close_cell()
        core.start(50_000.0)
        return core

    aged, fresh = core_with(1e-6), core_with(None)
    assert aged.model.time_s == 50_000.0 and fresh.model.time_s == 50_000.0
    assert aged.model.sd_grid()[0, 0] > 1.5 * fresh.model.sd_grid()[0, 0]
    # exactly the noise variance grown by the rate times the age at the decision
    noise = aged.model.effective_noise_var_c2()
    assert noise[0] - aged.model.parameters.noise_var_c2 == pytest.approx(1e-6 * 50_000.0)


def _lines_of_held_and_crossed_cells(grid: MissionGrid, truth: np.ndarray, seed: int
                                     ) -> list[Observation]:
    """Every fourth column measured: alternate lines average 125 samples per cell (a held
    layer), the others 2 (a yo-yo's crossing), each sample with 0.005 C of noise."""
    rng = np.random.default_rng(seed)
    out = []
    for ix in range(1, grid.nx, 4):
        for iy in range(grid.ny):
            if grid.ocean[ix, iy]:
                n = 125 if ix % 8 == 1 else 2
                value = truth[ix, iy] + rng.normal(0.0, 0.005 / np.sqrt(n))
                out.append(Observation((ix, iy), float(value), 1e-6, f"v/{len(out)}",
                                       float(len(out)), n_samples=n))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_an_observation_counts_with_its_samples_noise_over_their_count(seed):
    """With sample_noise_var_c2 each cell mean counts with the learned noise plus the sample
    noise over its count: the model is the GP with those noises, and it maps the field better
    than one noise for every cell does (a held line's cells weigh more than a crossing's)."""
    grid = grid_with_land(30, 30)
    truth = 7.0 + smooth_field(grid, seed)
    obs = _lines_of_held_and_crossed_cells(grid, truth, seed)
    start = Hyperparameters(variance_c2=0.005, range_m=1500.0, noise_var_c2=1e-6)
    errors = []
    for sample_var in (0.0, 2.5e-5):
        gp = LearningGP(grid, np.full(grid.shape, 7.0), "matern32", start,
                        sample_noise_var_c2=sample_var)
        gp.assimilate(obs)
        assert gp.refits
        errors.append(float(np.abs(gp.mean_grid() - truth)[grid.ocean].mean()))
    p = gp.parameters
    ref = GridGP(grid, np.full(grid.shape, 7.0), Matern32Kernel(p.variance_c2, p.range_m),
                 backend="dense")
    ref.assimilate([Observation(o.cell, o.value_c, p.noise_var_c2 + 2.5e-5 / o.n_samples,
                                o.sample_id, o.time_s) for o in obs])
    assert np.allclose(gp.mean_grid()[grid.ocean], ref.mean_grid()[grid.ocean], atol=1e-9)
    assert np.allclose(gp.sd_grid()[grid.ocean], ref.sd_grid()[grid.ocean], atol=1e-9)
    assert errors[1] < 0.97 * errors[0]
