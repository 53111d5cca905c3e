"""Shared path reductions (``GridGP.path_prefixes``): a base path grown by legs, every prefix
at once, against the reductions of each path scored on its own."""

from __future__ import annotations

import numpy as np
import pytest
from test_gp_backends import coastal_grid, observations

from auvsampler.gp import GridGP, Matern32Kernel
from auvsampler.grid import MissionGrid

NOISE = 2.5e-5


def _gp(backend: str, grid: MissionGrid | None = None, **kw: object) -> GridGP:
    grid = grid or coastal_grid()
    gp = GridGP(grid, 7.5, Matern32Kernel(0.02, 3_000.0), backend=backend, **kw)
    gp.assimilate(observations(grid, 40, seed=2))
    return gp


def _legs(grid: MissionGrid) -> tuple[list[tuple[int, int]], list[list[tuple[int, int]]]]:
    sea = [tuple(int(v) for v in c) for c in np.argwhere(grid.ocean)]
    base = sea[100:106]
    legs = [sea[200:206], sea[300:302], sea[5:6], []]
    return base, legs


@pytest.mark.parametrize("backend", ["dense", "factor"])
@pytest.mark.parametrize("kind", ["variance", "sd"])
def test_every_prefix_of_every_leg_matches_the_path_scored_alone(backend, kind):
    gp = _gp(backend)
    base, legs = _legs(gp.grid)
    alone = gp.path_variance_reduction if kind == "variance" else gp.path_sd_reduction
    r, idx = gp.path_state_indices([(base, None), *((leg, None) for leg in legs)], NOISE)
    for b, shared in (([], idx[0][:0]), (base, idx[0])):
        got = getattr(gp.path_prefixes(), kind)(shared, idx[1:], r)
        assert [len(g) for g in got] == [len(leg) for leg in legs]
        for leg, values in zip(legs, got, strict=True):
            want = [alone([*b, *leg[: j + 1]], NOISE) for j in range(len(leg))]
            np.testing.assert_allclose(values, want, rtol=1e-9, atol=1e-12)


def test_a_volume_s_paths_are_of_its_first_layer():
    grid = MissionGrid(63.47, 7.52, 10, 9, 200.0, depths_m=(0.5, 3.0, 8.0))
    gp = GridGP(grid, 7.0, Matern32Kernel(0.002, 3_000.0), vertical_range_m=6.0)
    base, legs = [(0, 0), (0, 1)], [[(1, 1), (2, 2)]]
    r, idx = gp.path_state_indices([(base, None), (legs[0], None)], NOISE)
    got = gp.path_prefixes().variance(idx[0], idx[1:], r)[0]
    want = [gp.path_variance_reduction([*base, *legs[0][: j + 1]], NOISE) for j in range(2)]
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_the_shared_work_is_dropped_when_the_map_changes_and_never_copied():
    gp = _gp("dense")
    kept = gp.path_prefixes()
    assert gp.path_prefixes() is kept  # one decision's calls share it
    twin = gp.copy()
    assert twin.path_prefixes() is not kept  # a copy reads its own posterior
    gp.assimilate(observations(gp.grid, 3, seed=9, prefix="new"))
    fresh = gp.path_prefixes()
    assert fresh is not kept
    base, legs = _legs(gp.grid)
    r, idx = gp.path_state_indices([(base, None), (legs[0], None)], NOISE)
    np.testing.assert_allclose(fresh.variance(idx[0], idx[1:], r)[0][-1],
                               gp.path_variance_reduction([*base, *legs[0]], NOISE), rtol=1e-9)


def test_observations_of_one_cell_with_no_noise_are_refused_in_one_line():
    gp = _gp("dense")
    base, _ = _legs(gp.grid)
    r, idx = gp.path_state_indices([(base, None)], NOISE)
    # a noise variance that rounds away next to the prior variance: the same cell twice is
    # not positive definite
    with pytest.raises(ValueError, match="not positive definite"):
        gp.path_prefixes().variance(idx[0], [np.array([idx[0][0], idx[0][0]])], 1e-300)
