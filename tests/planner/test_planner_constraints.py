"""Constraints, relaxations and stop reasons of the planners (known answers on small grids)."""

import numpy as np
import pytest
from planner_support import TableModel, assert_valid_path, small_grid

from auvsampler.planner import (
    STOP_BUDGET,
    STOP_NO_PATH,
    STOP_NOTHING_LEFT,
    PlannerConfig,
    PlannerState,
    build_planner,
)
from auvsampler.planner.selection import NOTE_PEER_RELAXED, NOTE_REGION_RELAXED, NOTE_TRANSIT

GRID = small_grid()  # 10 x 8 cells of 200 m; quadrants split at ix = 5, iy = 4
NOTHING = np.zeros(GRID.shape, bool)


def decide(model, start=(0, 0), visited=NOTHING, iteration=0, grid=GRID, n_vehicles=1,
           vehicle_index=0, peers=None, positions=None, distance_left_m=None, **cfg):
    cfg.setdefault("planner", "greedy")
    cfg.setdefault("objective", "max_temperature")
    planner = build_planner(PlannerConfig(**cfg), grid, vehicle_index, n_vehicles)
    state = PlannerState(start, model, np.asarray(visited, bool), iteration, peers or {},
                         positions or {}, distance_left_m)
    decision = planner.decide(state)
    if decision.stop_reason is None:
        assert_valid_path(grid, start, decision.path)
        assert decision.path[-1] == decision.target
        assert decision.waypoint in decision.path
    else:
        assert decision.waypoint is None and decision.target is None and decision.path == []
    return decision


def hot(cells_values, grid=GRID, base=7.0, sd=0.2):
    mean = np.full(grid.shape, base)
    for cell, value in cells_values.items():
        mean[cell] = value
    return TableModel(grid, mean, sd)


def test_visited_cells_are_not_targets_and_not_on_the_path():
    model = hot({(6, 0): 9.0, (3, 5): 8.0})
    visited = np.zeros(GRID.shape, bool)
    visited[6, 0] = True
    d = decide(model, visited=visited)
    assert d.target == (3, 5)
    visited[3, 1:] = True  # a wall across the straight way to (6, ...)
    visited[3, 5] = False
    d = decide(hot({(8, 1): 9.0}), visited=visited)
    assert d.target == (8, 1)
    assert not any(visited[c] for c in d.path)


def test_uncertainty_cap_excludes_well_known_cells():
    sd = np.full(GRID.shape, 0.2)
    sd[7, 7] = 0.05
    mean = np.full(GRID.shape, 7.0)
    mean[7, 7], mean[2, 6] = 9.0, 8.0
    model = TableModel(GRID, mean, sd)
    assert decide(model).target == (7, 7)
    assert decide(model, uncertainty_cap_sd_c=0.09).target == (2, 6)
    all_low = TableModel(GRID, mean, 0.05)
    assert decide(all_low, uncertainty_cap_sd_c=0.09).stop_reason == STOP_NOTHING_LEFT


@pytest.mark.parametrize(
    ("partition", "part", "inside"),
    [
        ("halves_ns", "north", lambda c: c[1] >= 4),
        ("halves_ns", "south", lambda c: c[1] < 4),
        ("halves_ew", "west", lambda c: c[0] >= 5),
        ("halves_ew", "east", lambda c: c[0] < 5),
        ("quadrants", "north_west", lambda c: c[0] >= 5 and c[1] >= 4),
        ("quadrants", "south_west", lambda c: c[0] >= 5 and c[1] < 4),
        ("quadrants", "north_east", lambda c: c[0] < 5 and c[1] >= 4),
        ("quadrants", "south_east", lambda c: c[0] < 5 and c[1] < 4),
    ],
)
def test_fixed_partitions_keep_the_vehicle_in_its_part(partition, part, inside):
    rng = np.random.default_rng(7)
    model = TableModel(GRID, 7.0 + rng.random(GRID.shape))
    d = decide(model, start=(4, 3), partition=partition, region_part=part, n_vehicles=2)
    assert inside(d.target)
    mean = model.mean_grid()
    best_inside = max((mean[c], c) for c in GRID.cells() if inside(c) and c != (4, 3))[1]
    assert d.target == best_inside


def test_default_part_follows_the_vehicle_index():
    model = hot({(2, 6): 9.0, (2, 1): 8.0})
    assert decide(model, partition="halves_ns", vehicle_index=0, n_vehicles=2).target == (2, 1)
    assert decide(model, partition="halves_ns", vehicle_index=1, n_vehicles=2).target == (2, 6)


def test_region_is_left_only_when_nothing_is_left_in_it():
    model = hot({(2, 6): 9.0})
    visited = np.zeros(GRID.shape, bool)
    visited[:, :4] = True  # the whole south half sampled
    d = decide(model, start=(0, 0), visited=visited, partition="halves_ns", region_part="south",
               n_vehicles=2)
    assert d.target == (2, 6) and NOTE_REGION_RELAXED in d.notes
    d = decide(model, start=(0, 0), visited=visited, partition="halves_ns", region_part="south",
               n_vehicles=2, leave_region_when_done=False)
    assert d.stop_reason == STOP_NOTHING_LEFT


def test_peer_destination_quadrant_is_excluded_from_the_configured_iteration():
    model = hot({(8, 6): 9.0, (2, 2): 8.0})  # best in the north-west quadrant
    peers = {"auv-2": (9, 7)}  # the peer is heading for the north-west quadrant
    cfg = {"peer_exclusion": "quadrant", "peer_exclusion_from_iteration": 1}
    assert decide(model, start=(4, 3), peers=peers, iteration=0, **cfg).target == (8, 6)
    assert decide(model, start=(4, 3), peers=peers, iteration=1, **cfg).target == (2, 2)
    assert decide(model, start=(4, 3), peers=peers, iteration=7, **cfg).target == (2, 2)
    assert decide(model, start=(4, 3), peers=peers, iteration=7).target == (8, 6)


def test_peer_exclusion_is_relaxed_when_everything_else_is_done():
    model = hot({(8, 6): 9.0})
    visited = np.ones(GRID.shape, bool)
    visited[5:, 4:] = False  # only the north-west quadrant is left
    visited[4, 3] = False
    d = decide(model, start=(4, 3), visited=visited, peers={"auv-2": (9, 7)},
               peer_exclusion="quadrant")
    assert d.target == (8, 6) and NOTE_PEER_RELAXED in d.notes


def test_peer_destination_radius_exclusion():
    model = hot({(8, 6): 9.0, (6, 6): 8.5, (2, 2): 8.0})
    d = decide(model, peers={"p": (8, 6)}, peer_exclusion="radius", peer_exclusion_radius_m=300)
    assert d.target == (6, 6)  # 400 m from the peer's destination
    d = decide(model, peers={"p": (8, 6)}, peer_exclusion="radius", peer_exclusion_radius_m=500)
    assert d.target == (2, 2)


def test_peer_destination_outside_the_grid_is_ignored_with_a_note():
    model = hot({(8, 6): 9.0})
    d = decide(model, peers={"p": (40, 40)}, peer_exclusion="quadrant")
    assert d.target == (8, 6)
    assert any("outside the grid" in n for n in d.notes)


def test_opening_phase_heads_for_the_fixed_cell_first():
    model = hot({(2, 2): 9.0})
    cfg = {"opening_cell": (9, 7), "opening_iterations": 5}
    d = decide(model, iteration=0, **cfg)
    assert d.target == (9, 7) and d.waypoint == (1, 1)
    assert decide(model, iteration=4, start=(4, 4), **cfg).target == (9, 7)
    assert decide(model, iteration=5, start=(4, 4), **cfg).target == (2, 2)
    visited = np.zeros(GRID.shape, bool)
    visited[9, 7] = True
    assert decide(model, iteration=1, visited=visited, **cfg).target == (2, 2)
    assert decide(model, iteration=1, start=(9, 7), **cfg).target == (2, 2)


def test_safety_radius_keeps_targets_and_paths_away_from_peers():
    model = hot({(9, 0): 9.0, (9, 7): 8.0})
    peer_at = dict(zip(("east_m", "north_m"), GRID.cell_east_north_m(5, 0), strict=True))
    positions = {"p": (float(peer_at["east_m"]), float(peer_at["north_m"]))}
    # no radius: straight along iy = 0, through the peer's cell
    d = decide(model, start=(0, 0), positions=positions)
    assert d.target == (9, 0) and (5, 0) in d.path
    d = decide(model, start=(0, 0), positions=positions, safety_radius_m=450.0)
    assert d.target == (9, 0)
    coords = {c: np.hypot(*(np.array(GRID.cell_east_north_m(*c)) - np.array(positions["p"])))
              for c in d.path}
    assert min(coords.values()) >= 450.0
    d = decide(model, start=(0, 0), positions=positions, safety_radius_m=2000.0)
    assert d.target == (9, 7)  # (9, 0) is 800 m from the peer


def peer_distance_m(cell, position_m):
    return float(np.hypot(*(np.array(GRID.cell_east_north_m(*cell)) - np.array(position_m))))


def test_vehicle_inside_a_safety_radius_moves_away():
    model = hot({(9, 7): 9.0})
    positions = {"p": tuple(float(v) for v in GRID.cell_east_north_m(4, 3))}
    d = decide(model, start=(5, 4), positions=positions, safety_radius_m=1000.0)
    assert d.stop_reason is None
    for cell in d.path:
        assert peer_distance_m(cell, positions["p"]) >= peer_distance_m((5, 4), positions["p"])


def test_vehicle_cornered_by_a_peer_is_not_frozen():
    model = hot({(9, 7): 9.0})
    positions = {"p": tuple(float(v) for v in GRID.cell_east_north_m(1, 1))}
    d = decide(model, start=(0, 0), positions=positions, safety_radius_m=1000.0)
    assert d.stop_reason is None
    assert (1, 1) not in d.path
    assert any("safety radius" in n for n in d.notes)


def test_land_and_corner_cutting():
    land = np.zeros(GRID.shape, bool)
    land[4, :7] = True  # a wall with a gap at iy = 7
    grid = small_grid(land=land)
    model = hot({(8, 0): 9.0}, grid=grid)
    d = decide(model, start=(0, 0), grid=grid)
    assert d.target == (8, 0)
    assert (4, 7) in d.path
    # two land cells touching at a corner: the diagonal between them is not taken
    land = np.zeros(GRID.shape, bool)
    land[1, 0] = land[0, 1] = True
    grid = small_grid(land=land)
    d = decide(hot({(5, 5): 9.0}, grid=grid), start=(0, 0), grid=grid)
    assert d.stop_reason == STOP_NO_PATH
    # the same shape of visited cells is crossed diagonally (as the thesis's A* did)
    visited = np.zeros(GRID.shape, bool)
    visited[1, 0] = visited[0, 1] = True
    d = decide(hot({(5, 5): 9.0}), start=(0, 0), visited=visited)
    assert d.waypoint == (1, 1) and NOTE_TRANSIT not in d.notes


def test_unreachable_candidates_are_skipped_for_reachable_ones():
    land = np.zeros(GRID.shape, bool)
    land[6, 5:] = land[7:, 5] = True  # seals the north-west corner block ix >= 7, iy >= 6
    grid = small_grid(land=land)
    model = hot({(8, 7): 9.0, (2, 6): 8.0}, grid=grid)
    d = decide(model, start=(0, 0), grid=grid)
    assert d.target == (2, 6)


def test_distance_budget():
    model = hot({(9, 7): 9.0, (2, 0): 8.0})
    d = decide(model, start=(0, 0), distance_left_m=150.0)
    assert d.stop_reason == STOP_BUDGET
    d = decide(model, start=(0, 0), distance_left_m=500.0)
    assert d.target == (2, 0)  # (9, 7) is beyond the budget
    d = decide(model, start=(0, 0), distance_left_m=5000.0)
    assert d.target == (9, 7)


def test_step_cells_and_first_leg_waypoints():
    model = hot({(6, 0): 9.0})
    assert decide(model, step_cells=1).waypoint == (1, 0)
    assert decide(model, step_cells=3).waypoint == (3, 0)
    assert decide(model, step_cells=0).waypoint == (6, 0)
    assert decide(model, step_cells=20).waypoint == (6, 0)
    # a waypoint never lies beyond the distance budget (here during an opening phase)
    d = decide(model, step_cells=3, distance_left_m=450.0, opening_cell=(9, 0),
               opening_iterations=5)
    assert d.target == (9, 0) and d.waypoint == (2, 0)


def test_stop_reasons():
    model = hot({(5, 5): 9.0})
    everything = np.ones(GRID.shape, bool)
    assert decide(model, visited=everything).stop_reason == STOP_NOTHING_LEFT
    land = np.zeros(GRID.shape, bool)
    land[2, :3] = land[:3, 2] = True  # the vehicle in a 2 x 2 lagoon in the south-east
    grid = small_grid(land=land)
    visited = np.zeros(GRID.shape, bool)
    visited[:2, :2] = True
    d = decide(hot({(5, 5): 9.0}, grid=grid), grid=grid, visited=visited)
    assert d.stop_reason == STOP_NO_PATH


def test_bad_state_is_a_clear_error():
    planner = build_planner(PlannerConfig(), GRID, 0, 1)
    model = hot({})
    with pytest.raises(ValueError, match="outside the 10 x 8 grid"):
        planner.decide(PlannerState((10, 0), model, NOTHING, 0))
    with pytest.raises(ValueError, match="visited has shape"):
        planner.decide(PlannerState((0, 0), model, np.zeros((8, 10), bool), 0))
    with pytest.raises(ValueError, match="iteration"):
        planner.decide(PlannerState((0, 0), model, NOTHING, -1))
    with pytest.raises(ValueError, match="two integers"):
        planner.decide(PlannerState((0.5, 0), model, NOTHING, 0))
    other = TableModel(small_grid(8, 8), 7.0)
    with pytest.raises(ValueError, match="does not match"):
        planner.decide(PlannerState((0, 0), other, NOTHING, 0))


# -- thesis Fig. 4.26: the target walled off by visited cells, the vehicle enclosed -------------

def fig_4_26(interior_done: bool):
    """50 x 50 grid; the best |gradient| at [0, 17], sealed against the east edge by visited
    cells; the vehicle inside a closed ring of its own track."""
    grid = small_grid(50, 50)
    rng = np.random.default_rng(4)
    g_ix = 1e-5 * rng.random(grid.shape)
    g_iy = np.zeros(grid.shape)
    g_ix[0, 17] = 1e-3
    visited = np.zeros(grid.shape, bool)
    for cell in [(0, 16), (1, 16), (1, 17), (1, 18), (0, 18)]:
        visited[cell] = True
    ring = np.zeros(grid.shape, bool)
    ring[20:31, 20:31] = True
    ring[21:30, 21:30] = False
    visited |= ring
    if interior_done:
        visited[21:30, 21:30] = True
    model = TableModel(grid, 7.0, 0.2, gradient=(g_ix, g_iy))
    return grid, model, visited


@pytest.mark.parametrize("planner", ["greedy", "lookahead"])
def test_fig_4_26_boxed_in_vehicle_carries_on(planner):
    grid, model, visited = fig_4_26(interior_done=True)
    start = (25, 25)
    d = decide(model, start=start, visited=visited, grid=grid, planner=planner,
               objective="max_abs_gradient", uncertainty_cap_sd_c=0.09)
    assert d.stop_reason is None
    assert d.target == (0, 17)
    assert max(abs(d.waypoint[0] - 25), abs(d.waypoint[1] - 25)) == 1
    assert NOTE_TRANSIT in d.notes
    # the thesis's behaviour, made explicit: without transit the planner says why it stops
    d = decide(model, start=start, visited=visited, grid=grid, planner=planner,
               objective="max_abs_gradient", allow_transit=False)
    assert d.stop_reason == STOP_NO_PATH


def test_fig_4_26_vehicle_first_samples_what_it_can_reach():
    grid, model, visited = fig_4_26(interior_done=False)
    visited[25, 25] = True
    d = decide(model, start=(25, 25), visited=visited, grid=grid, objective="max_abs_gradient")
    assert d.stop_reason is None
    assert 21 <= d.target[0] <= 29 and 21 <= d.target[1] <= 29
    assert NOTE_TRANSIT not in d.notes


def test_malformed_peer_data_is_ignored_with_a_note():
    model = hot({(8, 6): 9.0})
    d = decide(model, peers={"p": "north", "q": (1.5, 2)},
               positions={"p": (float("nan"), 0.0), "q": "here"},
               peer_exclusion="quadrant", partition="voronoi", safety_radius_m=300.0)
    assert d.target == (8, 6)
    assert sum("ignored" in n for n in d.notes) == 4
