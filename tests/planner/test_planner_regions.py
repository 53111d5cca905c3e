"""Region assignment for N vehicles: fixed partitions and Voronoi cells."""

import numpy as np
import pytest
from planner_support import TableModel, small_grid

from auvsampler.planner import PlannerConfig, PlannerState, build_planner
from auvsampler.planner.regions import n_parts, partition_mask, resolve_part, voronoi_mask

GRID = small_grid()


@pytest.mark.parametrize("partition", ["halves_ns", "halves_ew", "quadrants",
                                       "strips_ns", "strips_ew"])
@pytest.mark.parametrize("n_vehicles", [1, 2, 3, 4])
def test_fixed_partitions_tile_the_grid(partition, n_vehicles):
    count = n_parts(partition, n_vehicles)
    masks = [partition_mask(GRID, partition, k, n_vehicles) for k in range(count)]
    total = np.sum(masks, axis=0)
    assert (total == 1).all()
    sizes = [int(m.sum()) for m in masks]
    assert max(sizes) - min(sizes) <= max(GRID.shape)


def test_strips_for_three_vehicles():
    masks = [partition_mask(GRID, "strips_ew", k, 3) for k in range(3)]
    assert [sorted(set(np.nonzero(m)[0])) for m in masks] == [[0, 1, 2, 3], [4, 5, 6],
                                                              [7, 8, 9]]
    masks = [partition_mask(GRID, "strips_ns", k, 3) for k in range(3)]
    assert [sorted(set(np.nonzero(m)[1])) for m in masks] == [[0, 1, 2], [3, 4, 5], [6, 7]]
    assert resolve_part("strips_ew", None, 4, 3) == 1


def test_voronoi_cells_of_three_vehicles():
    cells = [(1, 1), (8, 1), (5, 6)]
    pos = [tuple(float(v) for v in GRID.cell_east_north_m(*c)) for c in cells]
    masks = [voronoi_mask(GRID, pos[i], [p for j, p in enumerate(pos) if j != i])
             for i in range(3)]
    assert (np.sum(masks, axis=0) >= 1).all()
    for i, c in enumerate(cells):
        assert masks[i][c]
    coords = GRID.cell_coords_m().reshape(*GRID.shape, 2)
    for cell in GRID.cells():
        d = [np.hypot(*(coords[cell] - np.array(p))) for p in pos]
        for i in range(3):
            assert masks[i][cell] == (d[i] <= min(d))


def test_each_of_three_vehicles_plans_inside_its_voronoi_cell():
    cells = [(1, 1), (8, 1), (5, 6)]
    pos = {f"auv-{i}": tuple(float(v) for v in GRID.cell_east_north_m(*c))
           for i, c in enumerate(cells)}
    mean = np.full(GRID.shape, 7.0)
    mean[9, 0] = 9.0  # best cell of the grid, in vehicle 1's cell
    mean[0, 7] = 8.0  # second best, nearer to vehicle 2 (5.1 cells) than to vehicle 0 (6.1)
    model = TableModel(GRID, mean, 0.2)
    visited = np.zeros(GRID.shape, bool)
    cfg = PlannerConfig(planner="greedy", objective="max_temperature", partition="voronoi")
    targets = []
    for i, cell in enumerate(cells):
        me = f"auv-{i}"
        peers = {k: v for k, v in pos.items() if k != me}
        planner = build_planner(cfg, GRID, i, 3)
        d = planner.decide(PlannerState(cell, model, visited, 0, peer_positions_m=peers))
        own = voronoi_mask(GRID, pos[me], peers.values())
        assert own[d.target]
        targets.append(d.target)
    assert targets[1] == (9, 0)
    assert targets[2] == (0, 7)
    assert len(set(targets)) == 3
