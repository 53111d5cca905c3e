"""``[gp] departure_exponent``: inside the measured area the map is the GP's; outside it, what
was measured moves the map only as far as the model is sure of it.

The field: a forecast right in the large, with water 0.2 C warmer than forecast in the three
columns measured and 0.1 C colder from the sixth column on. A Matern 3/2 GP of 3 km range
carries the warm departure a kilometre and more into the cold water, so the free map ends
worse than the forecast it started from (MAE 0.127 against 0.103 C); scaled outside the
measured columns by the share of variance removed, squared, it ends better (0.099 C).
"""

from __future__ import annotations

import numpy as np
import pytest

from auvsampler.gp.config import GPConfig
from auvsampler.gp.gridgp import GridGP
from auvsampler.gp.kernels import make_kernel
from auvsampler.gp.model_factory import model_builder
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation

PRIOR_C = 10.0


def _grid(**kw) -> MissionGrid:
    return MissionGrid(63.4, 10.4, 30, 11, 200.0, **kw)


def _truth() -> np.ndarray:
    ix = np.arange(30)[:, None] * np.ones((1, 11))
    return PRIOR_C + np.where(ix < 3, 0.2, np.where(ix < 5, 0.0, -0.1))


def _measured(columns: range = range(3), layer: int = 0) -> list[Observation]:
    truth = _truth()
    return [Observation((i, j), truth[i, j], 1e-6, f"s{layer}-{i}-{j}", 0.0, layer=layer)
            for i in columns for j in range(11)]


def _map(exponent: float, observations: list[Observation] | None = None) -> GridGP:
    gp = GridGP(_grid(), PRIOR_C, make_kernel("matern32", 0.01, 3000.0),
                departure_exponent=exponent)
    gp.assimilate(_measured() if observations is None else observations)
    return gp


def test_exponent_zero_is_the_posterior_mean() -> None:
    free = GridGP(_grid(), PRIOR_C, make_kernel("matern32", 0.01, 3000.0))
    free.assimilate(_measured())
    np.testing.assert_array_equal(_map(0.0).mean_grid(), free.mean_grid())


def test_the_free_map_carries_the_warm_water_into_the_cold_and_the_scaled_one_does_not() -> None:
    truth = _truth()
    prior_mae = np.abs(PRIOR_C - truth).mean()
    free, scaled = (np.abs(_map(g).mean_grid() - truth).mean() for g in (0.0, 2.0))
    assert free > prior_mae * 1.2
    assert scaled < prior_mae


def test_outside_the_measured_area_the_departure_fades_with_the_certainty() -> None:
    free, scaled = _map(0.0), _map(1.0)
    share = 1.0 - scaled.variance_grid() / GridGP(
        _grid(), PRIOR_C, make_kernel("matern32", 0.01, 3000.0)).variance_grid()
    outside = np.arange(30) >= 3
    np.testing.assert_allclose((scaled.mean_grid() - PRIOR_C)[outside],
                               ((free.mean_grid() - PRIOR_C) * share)[outside], atol=1e-12)
    assert (scaled.mean_grid() - PRIOR_C)[10, 5] < 0.2 * (free.mean_grid() - PRIOR_C)[10, 5]


def test_inside_the_measured_area_the_map_is_the_gps() -> None:
    ring = [o for o in _measured(range(12)) if o.cell[0] in (0, 11) or o.cell[1] in (0, 10)]
    free, scaled = _map(0.0, ring), _map(2.0, ring)
    inside = scaled.inside_measured_area()
    assert inside.sum() == 12 * 11  # the ring's columns and all it encloses
    np.testing.assert_array_equal(scaled.mean_grid()[:12], free.mean_grid()[:12])
    assert not np.array_equal(scaled.mean_grid()[12:], free.mean_grid()[12:])


def test_cells_in_a_line_are_their_own_measured_area() -> None:
    line = [o for o in _measured() if o.cell[0] == 1]
    gp = _map(1.0, line)
    assert gp.inside_measured_area().sum() == 11


def test_a_volume_is_scaled_by_columns() -> None:
    grid = _grid(depths_m=(0.5, 5.0))
    gp = GridGP(grid, PRIOR_C, make_kernel("matern32", 0.01, 3000.0), vertical_range_m=20.0,
                departure_exponent=1.0)
    gp.assimilate(_measured(layer=0))
    departure = gp.mean_grid() - PRIOR_C
    assert departure.shape == (2, 30, 11)
    assert abs(departure[1, 10, 5]) < abs(departure[1, 3, 5]) < abs(departure[0, 3, 5]) + 1e-12


def test_the_setting_reaches_the_learning_map() -> None:
    grid = _grid()
    east = np.linspace(-1.0, 1.0, 30)[:, None] * np.ones((1, 11))
    north = np.ones((30, 1)) * np.linspace(-1.0, 1.0, 11)[None, :]
    steps = PRIOR_C + 0.05 * np.stack([east, -east, north, -north])
    prior = steps.mean(axis=0)
    far = {}
    for exponent in (0.0, 2.0):
        config = GPConfig(kernel="matern32", learning="online", departure_exponent=exponent)
        model = model_builder(config, grid, prior, steps)()
        model.assimilate([Observation(o.cell, prior[o.cell] + 0.2, 1e-6, o.sample_id, 0.0)
                          for o in _measured()])
        far[exponent] = (model.mean_grid() - prior)[20, 5]
    assert abs(far[2.0]) < abs(far[0.0])


def test_a_bad_value_is_named() -> None:
    with pytest.raises(ValueError, match="departure_exponent"):
        GPConfig.from_dict({"departure_exponent": -1})
    with pytest.raises(ValueError, match="departure_exponent"):
        GridGP(_grid(), PRIOR_C, make_kernel("matern32", 0.01, 3000.0),
               departure_exponent=float("nan"))
