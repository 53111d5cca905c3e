"""Move rules, the Dijkstra search and the thesis's A* (pathfinding package) agree."""

import math

import numpy as np
import pytest
from planner_support import small_grid

from auvsampler.grid import MissionGrid
from auvsampler.planner.paths import AStar, MoveGraph, astar_path, path_length_m

SHARED_ASTAR = AStar()  # reused across the random maps: updates in place must stay correct


def test_axes_are_mapped_to_ix_iy():
    grid = small_grid(10, 8)
    free = np.zeros(grid.shape, bool)
    path = astar_path((0, 0), (6, 0), free, free)
    assert path == [(i, 0) for i in range(1, 7)]
    path = astar_path((0, 0), (0, 5), free, free)
    assert path == [(0, j) for j in range(1, 6)]
    reach = MoveGraph(grid).search((0, 0), free, free)
    assert reach.dist_m[6, 0] == pytest.approx(1200.0)
    assert reach.dist_m[3, 3] == pytest.approx(3 * math.sqrt(2) * 200.0)
    assert reach.path_to((3, 3)) == [(1, 1), (2, 2), (3, 3)]


def test_soft_obstacles_allow_diagonal_slips_hard_ones_do_not():
    grid = small_grid(4, 4)
    wall = np.zeros(grid.shape, bool)
    wall[1, 0] = wall[0, 1] = True
    none = np.zeros(grid.shape, bool)
    assert astar_path((0, 0), (3, 3), none, wall)[0] == (1, 1)
    assert astar_path((0, 0), (3, 3), wall, none) == []
    graph = MoveGraph(grid)
    assert np.isfinite(graph.search((0, 0), none, wall).dist_m[3, 3])
    assert not np.isfinite(graph.search((0, 0), wall, none).dist_m[3, 3])
    # a hard cell beside a diagonal forbids it even when the other side is free
    hard = np.zeros(grid.shape, bool)
    hard[1, 0] = True
    assert graph.search((0, 0), hard, none).dist_m[1, 1] == pytest.approx(400.0)


@pytest.mark.parametrize("seed", range(12))
def test_astar_and_dijkstra_find_equally_short_valid_paths(seed):
    rng = np.random.default_rng(seed)
    grid = small_grid(14, 11)
    hard = rng.random(grid.shape) < 0.15
    soft = rng.random(grid.shape) < 0.2
    start = (0, 0)
    hard[start] = soft[start] = False
    reach = MoveGraph(grid).search(start, hard, soft)
    free = ~(hard | soft)
    checked = 0
    for target in zip(*np.nonzero(free), strict=True):
        target = (int(target[0]), int(target[1]))
        if target == start:
            continue
        path = SHARED_ASTAR.path(start, target, hard, soft)
        if not np.isfinite(reach.dist_m[target]):
            assert path == []
            continue
        checked += 1
        for p in (path, reach.path_to(target)):
            assert p[-1] == target
            assert not any(hard[c] or soft[c] for c in p)
            assert path_length_m(start, p, 200.0) == pytest.approx(reach.dist_m[target])
            prev = start
            for c in p:
                dx, dy = c[0] - prev[0], c[1] - prev[1]
                assert max(abs(dx), abs(dy)) == 1
                if dx and dy:
                    assert not hard[prev[0] + dx, prev[1]] and not hard[prev[0], prev[1] + dy]
                prev = c
    assert checked > 20


def test_the_planners_of_one_grid_share_its_move_graph_while_the_grid_lives():
    import gc
    import weakref

    grid = MissionGrid(63.44, 10.40, 12, 9, 100.0)
    graph = MoveGraph.of(grid)
    assert MoveGraph.of(grid) is graph
    assert MoveGraph.of(MissionGrid(63.44, 10.40, 12, 9, 100.0)) is not graph  # another grid
    kept = weakref.ref(graph)
    del grid, graph
    gc.collect()
    assert kept() is None  # the shared graph goes with its grid


@pytest.mark.parametrize("seed", range(6))
def test_a_reused_astar_finds_the_paths_of_a_fresh_one_and_of_the_library(seed):
    """Searches reset only what the last one changed, and list neighbours in the library's
    order: the same cells as a fresh search, and as ``pathfinding``'s own grid where there is
    no hard obstacle (its ties broken alike)."""
    from pathfinding.core.diagonal_movement import DiagonalMovement
    from pathfinding.core.grid import Grid
    from pathfinding.finder.a_star import AStarFinder

    rng = np.random.default_rng(100 + seed)
    shape = (14, 11)
    none = np.zeros(shape, bool)
    hard = rng.random(shape) < 0.1
    reused = AStar()
    for _ in range(15):
        soft = rng.random(shape) < (0.25 if _ % 3 else 0.0)  # open water: many ties
        start = tuple(int(v) for v in rng.integers(0, shape))
        target = tuple(int(v) for v in rng.integers(0, shape))
        assert reused.path(start, target, hard, soft) == AStar().path(start, target, hard, soft)
        walkable = ~soft
        walkable[start] = True
        library = Grid(matrix=walkable.astype(int).tolist())
        nodes, _ = AStarFinder(diagonal_movement=DiagonalMovement.always).find_path(
            library.node(start[1], start[0]), library.node(target[1], target[0]), library)
        expected = [(n.y, n.x) for n in nodes[1:]] if walkable[target] else []
        fresh = AStar().path(start, target, none, soft)
        assert fresh == expected and reused.path(start, target, none, soft) == expected
