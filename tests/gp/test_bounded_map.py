"""``[gp] bound_to_measured``: the map departs from the forecast no further than the
measurements did.

Three cells measured along a steep stretch (0.5, 0.3 and 0.1 C colder than the forecast) are
fitted by a Matern 3/2 GP whose slope carries on past them: the unbounded map has the water
beyond up to 0.12 C *warmer* than the forecast, which no measurement said. The bounded map
keeps every departure between the coldest one measured and 0.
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
STEEP_C = (-0.5, -0.3, -0.1)


def _grid(**kw) -> MissionGrid:
    return MissionGrid(63.4, 10.4, 20, 11, 200.0, **kw)


def _steep(layer: int = 0) -> list[Observation]:
    return [Observation((i, 5), PRIOR_C + d, 1e-6, f"s{layer}-{i}", 0.0, layer=layer)
            for i, d in enumerate(STEEP_C)]


def _departure(bound: bool, grid: MissionGrid | None = None, **kw) -> np.ndarray:
    gp = GridGP(grid or _grid(), PRIOR_C, make_kernel("matern32", 0.01, 3000.0),
                bound_mean=bound, **kw)
    gp.assimilate(_steep())
    return gp.mean_grid() - PRIOR_C


def test_an_unbounded_smooth_map_overshoots_past_a_steep_stretch() -> None:
    free = _departure(False)
    assert free.max() > 0.1  # warmer than the forecast where every cell measured was colder


def test_the_bounded_map_stays_within_the_departures_measured() -> None:
    free, bounded = _departure(False), _departure(True)
    assert bounded.min() >= min(STEEP_C) - 1e-12
    assert bounded.max() <= 1e-12
    inside = (free >= min(STEEP_C)) & (free <= 0.0)
    np.testing.assert_array_equal(bounded[inside], free[inside])
    np.testing.assert_allclose(bounded[:3, 5], STEEP_C, atol=1e-3)  # the measured cells


def test_the_bound_leaves_the_sd_and_an_empty_map_alone() -> None:
    kernel = make_kernel("matern32", 0.01, 3000.0)
    free, bounded = (GridGP(_grid(), PRIOR_C, kernel, bound_mean=b) for b in (False, True))
    np.testing.assert_array_equal(bounded.mean_grid(), free.mean_grid())
    assert bounded.measured_departure_bounds_c() == (0.0, 0.0)
    for gp in (free, bounded):
        gp.assimilate(_steep())
    np.testing.assert_array_equal(bounded.sd_grid(), free.sd_grid())
    assert bounded.measured_departure_bounds_c() == pytest.approx((-0.5, 0.0))


def test_a_volume_is_bounded_too() -> None:
    grid = _grid(depths_m=(0.5, 5.0))
    gp = GridGP(grid, PRIOR_C, make_kernel("matern32", 0.01, 3000.0), bound_mean=True,
                vertical_range_m=20.0)
    gp.assimilate(_steep(layer=0))
    departure = gp.mean_grid() - PRIOR_C
    assert departure.shape == (2, 20, 11)
    assert np.nanmax(departure) <= 1e-12 and np.nanmin(departure) >= min(STEEP_C) - 1e-12


def test_the_setting_reaches_the_learning_map() -> None:
    grid = _grid()
    east = np.linspace(-1.0, 1.0, 20)[:, None] * np.ones((1, 11))
    north = np.ones((20, 1)) * np.linspace(-1.0, 1.0, 11)[None, :]
    steps = PRIOR_C + 0.05 * np.stack([east, -east, north, -north])  # smooth anomalies
    prior = steps.mean(axis=0)
    for bound in (False, True):
        config = GPConfig(kernel="matern32", learning="online", bound_to_measured=bound)
        model = model_builder(config, grid, prior, steps)()
        model.assimilate([Observation((i, 5), prior[i, 5] + d, 1e-6, f"s{i}", 0.0)
                          for i, d in enumerate(STEEP_C)])
        departure = model.mean_grid() - prior
        assert (departure.max() <= 1e-12) == bound


def test_a_bad_value_is_named() -> None:
    with pytest.raises(ValueError, match="gp.bound_to_measured must be true or false"):
        GPConfig.from_dict({"bound_to_measured": "yes"})
