"""Build a vehicle's planner from its configuration."""

from __future__ import annotations

import numpy as np

from auvsampler.grid import MissionGrid
from auvsampler.planner.config import PlannerConfig
from auvsampler.planner.greedy import GreedyPlanner
from auvsampler.planner.lookahead import LookaheadPlanner
from auvsampler.planner.objectives import make_objective
from auvsampler.planner.regions import partition_mask, resolve_part
from auvsampler.planner.state import Planner
from auvsampler.planner.sweep import SweepPlanner
from auvsampler.planner.transects import TransectPlanner

_PLANNERS = {"greedy": GreedyPlanner, "lookahead": LookaheadPlanner,
             "transects": TransectPlanner, "sweep": SweepPlanner}


def build_planner(config: PlannerConfig, grid: MissionGrid, vehicle_index: int,
                  n_vehicles: int, steps_c: np.ndarray | None = None) -> Planner:
    """The planner of vehicle ``vehicle_index`` (0-based) of ``n_vehicles``.

    Checks the parts of the configuration that depend on the grid or the fleet (opening cell,
    region part) and raises ValueError naming the key. Planners are deterministic.
    ``steps_c`` (the ocean model's time steps) feeds the sweep planner's transect orientation.
    """
    if n_vehicles < 1:
        raise ValueError(f"n_vehicles must be at least 1, got {n_vehicles}")
    if not 0 <= vehicle_index < n_vehicles:
        raise ValueError(f"vehicle_index must be in 0..{n_vehicles - 1}, got {vehicle_index}")
    if config.opening_cell is not None:
        if not grid.contains(config.opening_cell):
            raise ValueError(f"planner.opening_cell {list(config.opening_cell)} is outside the "
                             f"{grid.nx} x {grid.ny} grid")
        if not grid.is_ocean(config.opening_cell):
            raise ValueError(f"planner.opening_cell {list(config.opening_cell)} is on land")
    region = None
    if config.partition not in ("none", "voronoi"):
        part = resolve_part(config.partition, config.region_part, vehicle_index, n_vehicles)
        region = partition_mask(grid, config.partition, part, n_vehicles)
    elif config.region_part is not None:
        raise ValueError(f"planner.region_part needs a fixed partition, partition is "
                         f"{config.partition!r}")
    objective = make_objective(
        config.objective,
        gradient_bearing_deg=config.gradient_bearing_deg,
        kappa=config.kappa,
        ei_xi_c=config.ei_xi_c,
        value_seek=config.value_seek,
        noise_var_c2=config.noise_var_c2,
        mix=config.mix,
    )
    if config.planner == "sweep":
        return SweepPlanner(config, grid, objective, region, steps_c=steps_c)
    if config.transect_axis == "auto":
        raise ValueError("planner.transect_axis = 'auto' needs planner = 'sweep'")
    return _PLANNERS[config.planner](config, grid, objective, region)
