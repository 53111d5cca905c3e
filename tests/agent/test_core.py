"""The decision core: aggregation per cell, assimilation, peers, plan-ahead."""

from __future__ import annotations

import numpy as np
import pytest

from auvsampler.agent.aggregation import CellAggregator
from auvsampler.agent.core import STOP_ROUTE_DONE, DecisionCore
from auvsampler.agent.core_types import CoreStats
from auvsampler.gp import ExponentialKernel, GridGP
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation
from auvsampler.planner import PlannerConfig, build_planner

NOISE = 2.5e-5


def small_grid() -> MissionGrid:
    land = np.zeros((8, 6), bool)
    land[7, 5] = True
    return MissionGrid(63.47, 7.52, 8, 6, 200.0, land)


def make_core(grid: MissionGrid, name: str = "auv1", model: GridGP | None = None,
              planner_table: dict | None = None, route=None) -> DecisionCore:
    prior = np.full(grid.shape, 7.5)
    model = model or GridGP(grid, prior, ExponentialKernel(0.04, 2000.0))
    planner = None
    if route is None:
        cfg = PlannerConfig.from_dict({"planner": "greedy", "objective": "variance_reduction",
                                       "noise_var_c2": NOISE, **(planner_table or {})})
        planner = build_planner(cfg, grid, 0, 1)
    return DecisionCore(name=name, grid=grid, model=model, planner=planner, depth_m=0.5,
                        speed_m_s=1.6, noise_var_c2=NOISE, start_cell=(0, 0), route=route)


def batch_posterior_mean(grid: MissionGrid, prior: float, kernel, obs: list[Observation]
                         ) -> np.ndarray:
    coords = grid.cell_coords_m()
    sea = grid.ocean_flat_indices
    idx = np.array([grid.flat_index(o.cell) for o in obs])
    d = np.linalg.norm(coords[:, None, :] - coords[None, :, :], axis=2)
    k = kernel(d)
    k_oo = k[np.ix_(idx, idx)] + np.diag([o.noise_var_c2 for o in obs])
    y = np.array([o.value_c for o in obs]) - prior
    mean = prior + k[:, idx] @ np.linalg.solve(k_oo, y)
    out = np.full(grid.n_cells, np.nan)
    out[sea] = mean[sea]
    return out.reshape(grid.shape)


def test_aggregator_averages_every_sample_once() -> None:
    agg = CellAggregator("auv1", NOISE)
    assert agg.add(0, (0, 0), 7.0) == []
    assert agg.add(1, (0, 0), 8.0) == []
    [closed] = agg.add(2, (1, 0), 9.0)
    assert closed.n_samples == 2
    assert closed.observation.value_c == pytest.approx(7.5)
    assert closed.observation.sample_id == "auv1/0"
    [left] = agg.add(3, None, 1.0)  # leaving the grid closes the cell
    assert left.observation.value_c == 9.0
    assert agg.close() == []
    with pytest.raises(ValueError, match="noise_var_c2"):
        CellAggregator("x", 0.0)


def test_core_matches_batch_gp_on_recorded_samples() -> None:
    grid = small_grid()
    core = make_core(grid)
    rng = np.random.default_rng(3)
    # a track crossing several cells, 1 Hz samples
    e0, n0 = grid.cell_east_north_m(0, 0)
    e1, n1 = grid.cell_east_north_m(5, 4)
    t = np.arange(900.0)
    east = e0 + (e1 - e0) * t / t[-1]
    north = n0 + (n1 - n0) * t / t[-1]
    lat, lon = grid.east_north_m_to_latlon(east, north)
    values = 7.5 + 0.1 * np.sin(east / 500.0) + rng.normal(0, 0.01, t.size)
    closed = core.add_samples(t, lat, lon, values)
    [last] = core.close_cell()
    obs = [c.observation for c in closed] + [last.observation]
    # every sample counted exactly once, averaged per visit of a cell
    assert sum(c.n_samples for c in closed) + last.n_samples == t.size
    ix, iy = grid.cell_of_east_north(east, north)
    first_cell = obs[0].cell
    in_first = (ix == first_cell[0]) & (iy == first_cell[1])
    assert obs[0].value_c == pytest.approx(values[in_first].mean())
    expected = batch_posterior_mean(grid, 7.5, ExponentialKernel(0.04, 2000.0), obs)
    np.testing.assert_allclose(core.model.mean_grid(), expected, atol=1e-9, equal_nan=True)
    assert core.visited.sum() == len({o.cell for o in obs})


def test_peer_cells_are_idempotent_and_mark_visited() -> None:
    grid = small_grid()
    core = make_core(grid)
    peer = [Observation((3, 3), 7.9, NOISE, "auv2/0", 10.0, "auv2"),
            Observation((4, 3), 7.8, NOISE, "auv2/1", 11.0, "auv2")]
    assert core.merge_peer_observations(peer, peer="auv2") == 2
    mean = core.model.mean_grid().copy()
    assert core.merge_peer_observations(list(reversed(peer)) + peer, peer="auv2") == 0
    np.testing.assert_array_equal(core.model.mean_grid(), mean)
    assert core.visited[3, 3] and core.visited[4, 3]
    assert core.stats.peer_cells_received == 2
    assert core.take_outbox() == []  # peers' cells are not re-sent


def test_shared_model_counts_peer_cells_per_vehicle() -> None:
    grid = small_grid()
    model = GridGP(grid, np.full(grid.shape, 7.5), ExponentialKernel(0.04, 2000.0))
    a, b = make_core(grid, "a", model), make_core(grid, "b", model)
    lat, lon = grid.cell_centre_latlon((2, 2))
    a.add_sample(0.0, lat, lon, 8.0)
    a.close_cell()
    sent = a.take_outbox()
    assert len(sent) == 1 and a.model.n_observations == 1
    assert b.merge_peer_observations(sent, peer="a") == 1
    assert b.model is model and model.n_observations == 1 and b.visited[2, 2]


def test_plan_ahead_gives_the_next_waypoint_without_waiting() -> None:
    grid = small_grid()
    core = make_core(grid)
    first = core.start(0.0)
    assert first is not None and grid.contains(first.cell)
    core.plan_ahead(0.0)
    assert core._planned is not None
    nxt = core.waypoint_reached(100.0)
    assert nxt is not None and nxt.cell != first.cell
    assert max(abs(nxt.cell[0] - first.cell[0]), abs(nxt.cell[1] - first.cell[1])) == 1
    lat, lon = grid.cell_centre_latlon(nxt.cell)
    assert (nxt.lat_deg, nxt.lon_deg) == pytest.approx((lat, lon))


def test_route_ends_with_a_reason() -> None:
    grid = small_grid()
    core = make_core(grid, route=[(1, 1), (2, 2)])
    assert core.start(0.0).cell == (1, 1)
    assert core.waypoint_reached(1.0).cell == (2, 2)
    assert core.waypoint_reached(2.0) is None
    assert core.stop_reason == STOP_ROUTE_DONE


def test_samples_on_land_or_off_grid_are_not_assimilated() -> None:
    grid = small_grid()
    core = make_core(grid)
    lat, lon = grid.cell_centre_latlon((7, 5))
    core.add_sample(0.0, lat, lon, 7.0)
    core.add_sample(1.0, 80.0, 7.0, 7.0)
    core.add_sample(2.0, lat, lon, float("nan"))
    assert core.close_cell() == []
    assert core.model.n_observations == 0


def test_restore_puts_a_fresh_core_where_the_log_left_it() -> None:
    grid = small_grid()
    core = make_core(grid)
    own = [Observation((1, 1), 10.2, 1e-4, "auv1/0", 5.0, "auv1")]
    peer = [Observation((3, 3), 10.5, 1e-4, "auv2/0", 6.0, "auv2")]
    lat, lon = grid.cell_centre_latlon((1, 1))
    stats = CoreStats(samples=40, own_cells=1, peer_cells_received=1, waypoints_reached=2,
                      decisions=3, distance_m=250.0, planning_time_s=0.5)
    core.restore(own=own, peer_cells={"auv2": peer}, stats=stats, last_fix_latlon=(lat, lon))
    assert {o.sample_id for o in core.model.observations} == {"auv1/0", "auv2/0"}
    assert core.visited[1, 1] and core.visited[3, 3]
    assert core.stats == stats and core.stats is not stats
    # the restored fix is where distance counts on from; a moved vehicle adds none
    lat2, lon2 = grid.cell_centre_latlon((1, 2))
    core.add_position(10.0, lat2, lon2)
    assert core.stats.distance_m == pytest.approx(250.0 + grid.cell_size_m, rel=1e-3)
    core.add_position(11.0, lat, lon, travelled=False)
    assert core.stats.distance_m == pytest.approx(250.0 + grid.cell_size_m, rel=1e-3)
