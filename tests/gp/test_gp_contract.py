"""Both map implementations (``GridGP``, ``LearningGP``) keep the ``MapModel`` contract."""

from __future__ import annotations

import numpy as np
import pytest

from auvsampler.gp import GridGP, Matern32Kernel
from auvsampler.gp.online import LearningGP
from auvsampler.gp.online_fit import Hyperparameters
from auvsampler.grid import MissionGrid
from auvsampler.model import FieldModel, MapModel, Observation

PRIOR_C = 7.0
VARIANCE_C2 = 0.04
RANGE_M = 1500.0
NOISE_VAR_C2 = 1e-4
MEASURED = (5, 4)
FAR = (9, 0)
LAND = (0, 0)


def make_grid() -> MissionGrid:
    land = np.zeros((10, 8), bool)
    land[:2, :2] = True
    return MissionGrid(63.45, 7.5, 10, 8, 200.0, land)


def make_grid_gp() -> GridGP:
    return GridGP(make_grid(), PRIOR_C, Matern32Kernel(VARIANCE_C2, RANGE_M))


def make_learning_gp() -> LearningGP:
    grid = make_grid()
    start = Hyperparameters(VARIANCE_C2, RANGE_M, NOISE_VAR_C2)
    return LearningGP(grid, np.full(grid.shape, PRIOR_C), "matern32", start)


@pytest.fixture(params=[make_grid_gp, make_learning_gp], ids=["GridGP", "LearningGP"])
def model(request) -> MapModel:
    return request.param()


def obs(cell: tuple[int, int], value_c: float, sample_id: str, time_s: float = 0.0
        ) -> Observation:
    return Observation(cell, value_c, NOISE_VAR_C2, sample_id, time_s, source="auv1")


def test_both_implement_the_protocols(model):
    assert isinstance(model, MapModel)
    assert isinstance(model, FieldModel)
    assert model.grid.shape == (10, 8)


def test_assimilate_counts_new_observations_and_has_knows_their_ids(model):
    assert not model.has("auv1/0")
    assert model.assimilate([obs(MEASURED, 8.0, "auv1/0"), obs((6, 4), 7.9, "auv1/1")]) == 2
    assert model.has("auv1/0") and model.has("auv1/1") and not model.has("auv1/2")
    # a repeated id (a peer's data received twice) changes nothing
    before = model.mean_grid()
    assert model.assimilate([obs(MEASURED, 5.0, "auv1/0")]) == 0
    np.testing.assert_array_equal(model.mean_grid(), before)


def test_an_invalid_observation_raises_and_leaves_the_map_unchanged(model):
    model.assimilate([obs(MEASURED, 8.0, "auv1/0")])
    before = model.mean_grid()
    with pytest.raises(ValueError, match="land"):
        model.assimilate([obs((6, 4), 7.9, "auv1/1"), obs(LAND, 7.5, "auv1/2")])
    assert not model.has("auv1/1")
    assert [o.sample_id for o in model.observations] == ["auv1/0"]
    np.testing.assert_array_equal(model.mean_grid(), before)


def test_observations_are_held_in_order_as_given(model):
    given = [obs(MEASURED, 8.0, "auv1/0", 10.0), obs((6, 4), 7.9, "auv1/1", 20.0)]
    model.assimilate(given)
    held = model.observations
    assert list(held) == given
    held.clear()  # a new list: the caller cannot change what the map holds
    assert list(model.observations) == given


def test_mean_moves_to_the_measured_value_and_is_nan_on_land(model):
    prior = model.mean_grid()
    assert prior.shape == (10, 8) and np.isnan(prior[LAND])
    assert prior[MEASURED] == pytest.approx(PRIOR_C)
    model.assimilate([obs(MEASURED, 8.0, "auv1/0")])
    mean = model.mean_grid()
    assert mean[MEASURED] == pytest.approx(8.0, abs=0.01)
    assert PRIOR_C < mean[6, 4] < mean[MEASURED]  # correlated neighbour moves part way
    assert np.isnan(mean[LAND])


def test_sd_drops_at_the_measured_cell(model):
    prior_sd = model.sd_grid()
    model.assimilate([obs(MEASURED, 8.0, "auv1/0")])
    sd = model.sd_grid()
    assert np.isnan(sd[LAND])
    assert sd[MEASURED] < 0.1 * prior_sd[MEASURED]
    assert sd[MEASURED] < sd[FAR] <= prior_sd[FAR] + 1e-12
    assert sd[MEASURED] == pytest.approx(np.sqrt(NOISE_VAR_C2), rel=0.05)


def test_gradient_points_towards_a_warm_measurement(model):
    model.assimilate([obs(MEASURED, 8.0, "auv1/0")])
    d_ix, d_iy = model.gradient_grid()
    assert d_ix.shape == d_iy.shape == (10, 8)
    assert np.isnan(d_ix[LAND]) and np.isnan(d_iy[LAND])
    ix, iy = MEASURED
    assert d_ix[ix + 1, iy] < 0 < d_ix[ix - 1, iy]  # C per metre, warmer towards MEASURED
    assert d_iy[ix, iy + 1] < 0 < d_iy[ix, iy - 1]


def test_variance_reduction_is_least_where_already_measured(model):
    model.assimilate([obs(MEASURED, 8.0, "auv1/0")])
    vr = model.variance_reduction_grid(NOISE_VAR_C2)
    assert np.isnan(vr[LAND]) and (vr[model.grid.ocean] >= 0).all()
    assert vr[MEASURED] < vr[FAR]
    # a one-cell path removes what the per-cell grid says, and the map is not changed
    mean = model.mean_grid()
    assert model.path_variance_reduction([FAR], NOISE_VAR_C2) == pytest.approx(vr[FAR])
    assert model.path_variance_reduction([], NOISE_VAR_C2) == 0.0
    np.testing.assert_array_equal(model.mean_grid(), mean)
    # two cells jointly remove more than either alone, less than both apart
    pair = model.path_variance_reduction([FAR, (2, 7)], NOISE_VAR_C2)
    assert max(vr[FAR], vr[2, 7]) < pair <= vr[FAR] + vr[2, 7] + 1e-12


def test_sd_reduction_is_least_where_already_measured(model):
    model.assimilate([obs(MEASURED, 8.0, "auv1/0")])
    sdr = model.sd_reduction_grid(NOISE_VAR_C2)
    assert np.isnan(sdr[LAND]) and (sdr[model.grid.ocean] >= 0).all()
    assert sdr[MEASURED] < sdr[FAR]
    sd = model.sd_grid()
    assert model.path_sd_reduction([FAR], NOISE_VAR_C2) == pytest.approx(sdr[FAR])
    assert model.path_sd_reduction([], NOISE_VAR_C2) == 0.0
    np.testing.assert_array_equal(model.sd_grid(), sd)
