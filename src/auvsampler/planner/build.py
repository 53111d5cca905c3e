"""Build a vehicle's planner from its configuration."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from auvsampler.depth_profile import DEFAULT_MAX_PITCH_DEG
from auvsampler.grid import MissionGrid
from auvsampler.planner.config import PlannerConfig
from auvsampler.planner.depth import DepthChooser, DepthPlanning
from auvsampler.planner.greedy import GreedyPlanner
from auvsampler.planner.lookahead import LookaheadPlanner
from auvsampler.planner.objectives import make_objective
from auvsampler.planner.regions import partition_mask, resolve_part
from auvsampler.planner.state import Planner
from auvsampler.planner.sweep import SweepPlanner
from auvsampler.planner.transects import TransectPlanner

DEPTH_PLANNERS = ("greedy", "sweep")
"""The planners whose legs get depth plans on a grid of several layers."""
_PLANNERS: dict[str, Callable[..., Planner]] = {
    "greedy": GreedyPlanner, "lookahead": LookaheadPlanner, "transects": TransectPlanner,
    "sweep": SweepPlanner}


def check_layers_planned(config: PlannerConfig, grid: MissionGrid) -> None:
    """Raise ValueError when the planner cannot plan the grid's depth layers (only the greedy
    and sweep planners give their legs depth plans)."""
    if grid.n_layers > 1 and config.planner not in DEPTH_PLANNERS:
        raise ValueError(f"planner.planner = {config.planner!r} plans one depth layer; a grid "
                         f"of {grid.n_layers} layers needs planner = 'greedy' or 'sweep'")


def build_planner(config: PlannerConfig, grid: MissionGrid, vehicle_index: int,
                  n_vehicles: int, steps_c: np.ndarray | None = None,
                  prior_c: np.ndarray | None = None,
                  prior_sd_c: np.ndarray | None = None,
                  max_pitch_deg: float = DEFAULT_MAX_PITCH_DEG) -> Planner:
    """The planner of vehicle ``vehicle_index`` (0-based) of ``n_vehicles``.

    Checks the parts of the configuration that depend on the grid or the fleet (opening cell,
    region part) and raises ValueError naming the key. Planners are deterministic.
    ``steps_c`` (the ocean model's time steps) feeds the sweep planner's transect orientation,
    ``prior_c`` (the map's prior mean) its residual infill measure, ``prior_sd_c`` (the map's
    sd before any measurement) its ``pull_gate``.
    On a grid of several depth layers the greedy and sweep planners' legs get depth plans
    (``depth``, :mod:`auvsampler.planner.depth`; ``max_pitch_deg`` is the vehicle's pitch
    limit); the others plan one layer and are refused there.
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
    check_layers_planned(config, grid)
    if config.planner == "sweep":
        if config.pull_gate != "none" and (prior_c is None or prior_sd_c is None):
            raise ValueError(f"planner.pull_gate = {config.pull_gate!r} needs the map's prior "
                             "mean and sd")
        planner: Planner = SweepPlanner(config, grid, objective, region, steps_c=steps_c,
                                         prior_c=prior_c, prior_sd_c=prior_sd_c)
    elif config.transect_axis == "auto":
        raise ValueError("planner.transect_axis = 'auto' needs planner = 'sweep'")
    else:
        planner = _PLANNERS[config.planner](config, grid, objective, region)
    if grid.n_layers == 1 or config.depth == "layer":
        return planner
    return DepthPlanning(planner, DepthChooser(grid, objective, config.depth, max_pitch_deg,
                                               config.yoyo_gain_factor, config.yoyo_dwell_m,
                                               config.yoyo_span_tolerance,
                                               config.surface_hold_share))
