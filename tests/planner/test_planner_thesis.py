"""The thesis's Sim 1-12 (section 3.4) as planner tables for vehicle 1 and vehicle 2.

Each pair is run for a few decisions on the thesis's 50 x 50 grid with a model that learns the
visited cells, both vehicles sharing what they visited and where they are heading (except Sim 12,
which has no communication).
"""

import tomllib

import numpy as np
import pytest
from planner_support import TableModel, small_grid

from auvsampler.planner import PlannerConfig, PlannerState, build_planner

SIMS_TOML = """
[common]
planner = "greedy"
path_search = "astar"
uncertainty_cap_sd_c = 0.09

[sim1.vehicle1]
objective = "max_temperature"
uncertainty_cap_sd_c = 0.12
[sim1.vehicle2]
objective = "max_temperature"
uncertainty_cap_sd_c = 0.06

[sim2.vehicle1]
objective = "max_temperature"
[sim2.vehicle2]
objective = "min_temperature"

[sim3.vehicle1]
objective = "min_temperature"
[sim3.vehicle2]
objective = "max_temperature"

[sim4.vehicle1]
objective = "max_temperature"
partition = "halves_ns"
region_part = "north"
[sim4.vehicle2]
objective = "max_temperature"
partition = "halves_ns"
region_part = "south"

[sim5.vehicle1]
objective = "max_temperature"
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 2
[sim5.vehicle2]
objective = "max_temperature"
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 1

[sim6.vehicle1]
objective = "max_temperature"
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 1
[sim6.vehicle2]
objective = "max_temperature"
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 2

[sim7.vehicle1]
objective = "max_abs_gradient"
uncertainty_cap_sd_c = 0.08
[sim7.vehicle2]
objective = "max_abs_gradient"
uncertainty_cap_sd_c = 0.08

[sim8.vehicle1]
objective = "max_abs_gradient"
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 1
[sim8.vehicle2]
objective = "max_abs_gradient"
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 2

[sim9.vehicle1]
objective = "min_gradient"
gradient_bearing_deg = 315.0
opening_cell = [49, 49]
opening_iterations = 50
[sim9.vehicle2]
objective = "max_gradient"
gradient_bearing_deg = 315.0
opening_cell = [49, 0]
opening_iterations = 50

[sim10.vehicle1]
objective = "max_abs_gradient"
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 1
opening_cell = [49, 49]
opening_iterations = 50
[sim10.vehicle2]
objective = "max_abs_gradient"
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 2
opening_cell = [49, 0]
opening_iterations = 50

[sim11.vehicle1]
objective = "max_temperature"
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 1
opening_cell = [49, 49]
opening_iterations = 50
[sim11.vehicle2]
objective = "max_temperature"
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 2
opening_cell = [49, 0]
opening_iterations = 50

[sim12.vehicle1]
objective = "max_temperature"
opening_cell = [49, 49]
opening_iterations = 50
[sim12.vehicle2]
objective = "max_temperature"
opening_cell = [49, 0]
opening_iterations = 50
"""

SIMS = tomllib.loads(SIMS_TOML)
GRID = small_grid(50, 50)


class LearningModel(TableModel):
    """Mean becomes the truth and sd 0.01 where a cell was observed; sd falls off nearby."""

    def __init__(self, truth):
        super().__init__(GRID, np.full(GRID.shape, float(truth.mean())), 0.2)
        self.truth = truth

    def observe(self, cell):
        self.mean[cell] = self.truth[cell]
        ix, iy = np.indices(GRID.shape)
        d = np.hypot(ix - cell[0], iy - cell[1])
        self.sd = np.minimum(self.sd, 0.01 + 0.19 * (1.0 - np.exp(-d / 3.0)))


def truth_field():
    ix, iy = np.indices(GRID.shape)
    return 7.5 + 0.3 * np.sin(ix / 8.0) * np.cos(iy / 11.0) + 0.002 * ix


def run_pair(sim: str, iterations: int, communicate: bool = True):
    truth = truth_field()
    models = [LearningModel(truth) for _ in range(2)]
    tables = [PlannerConfig.from_tables(SIMS["common"], SIMS[sim][f"vehicle{v}"])
              for v in (1, 2)]
    planners = [build_planner(cfg, GRID, v, 2) for v, cfg in enumerate(tables)]
    cells = [(0, 0), (0, 49)]
    visited = [np.zeros(GRID.shape, bool), np.zeros(GRID.shape, bool)]
    targets: dict[int, tuple[int, int]] = {}
    for v in (0, 1):
        for u in ((0, 1) if communicate else (v,)):
            visited[u][cells[v]] = True
            models[u].observe(cells[v])
    tracks = [[cells[0]], [cells[1]]]
    for it in range(iterations):
        for v in (0, 1):
            peer = 1 - v
            dests = {"peer": targets[peer]} if communicate and peer in targets else {}
            pos = {"peer": tuple(map(float, GRID.cell_east_north_m(*cells[peer])))}
            state = PlannerState(cells[v], models[v], visited[v], it, dests,
                                 pos if communicate else {})
            d = planners[v].decide(state)
            assert d.stop_reason is None, (sim, v, it, d)
            assert max(abs(d.waypoint[0] - cells[v][0]), abs(d.waypoint[1] - cells[v][1])) == 1
            targets[v] = d.target
            cells[v] = d.waypoint
            tracks[v].append(d.waypoint)
            for u in ((0, 1) if communicate else (v,)):
                visited[u][d.waypoint] = True
                models[u].observe(d.waypoint)
    return tracks, targets


@pytest.mark.parametrize("sim", [f"sim{k}" for k in range(1, 13)])
def test_thesis_simulation_configs_run(sim):
    tracks, _ = run_pair(sim, 12, communicate=sim != "sim12")
    assert len(tracks[0]) == len(tracks[1]) == 13


def test_cross_opening_reaches_the_far_corners():
    tracks, _ = run_pair("sim11", 50)
    assert (49, 49) in tracks[0]
    assert (49, 0) in tracks[1]


def test_sim4_halves_keep_each_vehicle_on_its_side():
    _, targets = run_pair("sim4", 15)
    assert targets[0][1] >= 25 and targets[1][1] < 25
