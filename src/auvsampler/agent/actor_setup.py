"""One vehicle's share of a mission, built the way the fast simulator builds it.

The pieces here (mission fields, the vehicle's decision core with its GP and planner or
pre-planned route, the ocean-model time of a sample, metrics rows and the summary of a model's
metrics) mirror ``auvsampler.sim.engine`` so that the IMC actor and the simulator decide alike.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from auvsampler.agent.aggregation import ClosedCell
from auvsampler.agent.core import DecisionCore
from auvsampler.analysis.metrics import field_metrics, mae_c, rmse_c, time_mean
from auvsampler.config import ConfigError, MissionConfig, VehicleConfig
from auvsampler.grid import Cell, MissionGrid
from auvsampler.planner import build_planner
from auvsampler.premission import MissionFields, build_mission_fields
from auvsampler.sim.lawnmower import lawnmower_route
from oceanserver import OceanField, open_field

_KEEP = object()
_NETCDF_LOCK = threading.Lock()
"""HDF5 (under netCDF4) crashes when two threads open files at once: actors in one process
(tests) take turns."""


@dataclass
class VehicleMission:
    """A mission seen from one of its vehicles."""

    mission: MissionConfig
    vehicle: VehicleConfig
    index: int
    field: OceanField
    fields: MissionFields
    duration_s: float

    @property
    def grid(self) -> MissionGrid:
        return self.fields.grid

    @property
    def n_vehicles(self) -> int:
        return len(self.mission.vehicles)

    @property
    def budget_m(self) -> float:
        """Distance budget: the vehicle's speed over the mission time (as the simulator)."""
        return self.vehicle.speed_m_s * max(0.0, self.duration_s - self.vehicle.start_time_s)

    def full_route(self) -> list[Cell] | None:
        """The pre-planned route of a lawnmower vehicle (None for a planning vehicle)."""
        if self.vehicle.preplanned != "lawnmower":
            return None
        grid, n, i = self.grid, self.n_vehicles, self.index
        half = grid.ny // n
        rows = (i * half, grid.ny - 1 if i == n - 1 else (i + 1) * half - 1)
        return lawnmower_route(grid, self.vehicle.start_cell, rows, self.budget_m)


def prepare_vehicle_mission(mission: MissionConfig, vehicle_name: str,
                            duration_s: float | None = None) -> VehicleMission:
    """Open the mission's field and lay its grid, prior and truth; check the vehicle's start."""
    vehicle = mission.vehicle(vehicle_name)
    index = [v.name for v in mission.vehicles].index(vehicle_name)
    with _NETCDF_LOCK:
        field = open_field(mission.data_path())
    g = mission.grid
    fields = build_mission_fields(
        field, nx=g.nx, ny=g.ny, cell_size_m=g.cell_size_m,
        centre_latlon_deg=g.centre_latlon_deg, depth_m=g.depth_m, prior=mission.prior,
        truth_time_posix_s=mission.truth.time_posix_s(),
    )
    gp, _ = mission.gp.resolved(fields.grid, fields.steps_c, mission.prior)
    mission = replace(mission, gp=gp)
    if fields.grid.land[vehicle.start_cell]:
        raise ConfigError(f"vehicle {vehicle_name!r} starts on land at cell "
                          f"{list(vehicle.start_cell)}")
    duration = mission.duration_h * 3600.0 if duration_s is None else float(duration_s)
    if not duration > 0:
        raise ConfigError(f"mission duration must be positive, got {duration} s")
    return VehicleMission(mission, vehicle, index, field, fields, duration)


def build_core(vm: VehicleMission, *,
               on_cell: Callable[[ClosedCell], None] | None = None,
               on_decision: Callable[[dict[str, Any]], None] | None = None,
               start_cell: Cell | None = None, first_waypoint: Any = _KEEP,
               route_offset: int = 0, first_sequence: int = 0) -> DecisionCore:
    """The vehicle's decision core with its own GP (on the mission prior) and its planner.

    ``start_cell``/``first_waypoint`` default to the mission's; a resumed vehicle passes where
    it is and the waypoint it was driving to. ``route_offset`` skips route steps already taken.
    """
    mission, v, grid = vm.mission, vm.vehicle, vm.grid
    planner = route = None
    full = vm.full_route()
    if full is not None:
        route = full[route_offset:]
    else:
        planner = build_planner(mission.planner_config(v), grid, vm.index, vm.n_vehicles,
                                rng_seed=mission.seed * 1000 + vm.index,
                                steps_c=vm.fields.steps_c)
    return DecisionCore(
        name=v.name, grid=grid,
        model=mission.gp.model_builder(grid, vm.fields.prior_c, vm.fields.steps_c)(),
        planner=planner, depth_m=v.depth_m, speed_m_s=v.speed_m_s,
        noise_var_c2=mission.gp.noise_var_c2,
        start_cell=v.start_cell if start_cell is None else start_cell,
        first_waypoint=v.first_waypoint if first_waypoint is _KEEP else first_waypoint,
        distance_budget_m=vm.budget_m, route=route, on_cell=on_cell, on_decision=on_decision,
        first_sequence=first_sequence,
    )


class OceanTime:
    """The ocean-model time at which a sample taken at mission time ``t`` is read.

    ``[truth] sampling = "static"``: always the truth time; ``"evolving"``: the mission start
    (``truth.start``, else the file's first step) plus ``t`` (as the simulator's sampler).
    """

    def __init__(self, vm: VehicleMission) -> None:
        truth = vm.mission.truth
        self.evolving = truth.sampling == "evolving"
        self.truth_time_posix_s = float(vm.fields.truth_time_posix_s)
        start = truth.start_posix_s()
        self.start_posix_s = float(vm.field.time_posix_s[0]) if start is None else start
        self.last_step_posix_s = float(vm.field.time_posix_s[-1])

    def __call__(self, mission_s: np.ndarray) -> np.ndarray:
        t = np.asarray(mission_s, float)
        if self.evolving:
            return self.start_posix_s + t
        return np.full(t.shape, self.truth_time_posix_s)

    def clamped(self, mission_s: float) -> bool:
        """True when the sample time lies past the file's last step (it holds the last step)."""
        return bool(self.evolving and self.start_posix_s + mission_s > self.last_step_posix_s)


def metrics_row(vm: VehicleMission, model: Any, time_s: float, name: str, cells_sampled: int,
                distance_m: float) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """One metrics.csv row of a model against the truth, with its mean and sd grids."""
    mean, sd = model.mean_grid(), model.sd_grid()
    m = field_metrics(vm.fields.truth_c, mean, sd, land=vm.grid.land)
    row = {"time_s": float(time_s), "model": name, **m, "cells_sampled": int(cells_sampled),
           "distance_m": float(distance_m)}
    return row, mean, sd


def metrics_summary(rows: Sequence[dict[str, Any]], model: str) -> dict[str, float]:
    """The summary.json metrics of one model from its metrics rows (as the simulator)."""
    sel = [r for r in rows if r["model"] == model]
    if not sel:
        nan = float("nan")
        return {"mae_final": nan, "rmse_final": nan, "mae_hotspot_final": nan,
                "mean_sd_final": nan, "mae_time_mean": nan}
    final = sel[-1]
    t = np.array([r["time_s"] for r in sel], float)
    mae = np.array([r["mae_c"] for r in sel], float)
    return {
        "mae_final": final["mae_c"],
        "rmse_final": final["rmse_c"],
        "mae_hotspot_final": final["mae_hotspot_c"],
        "mean_sd_final": final["mean_sd_c"],
        "mae_time_mean": time_mean(t, mae),
    }


def mission_summary(vm: VehicleMission, core: DecisionCore, metrics_rows: Sequence[dict[str, Any]],
                    t_end_s: float, stop_reason: str, counters: dict[str, Any],
                    sampling_time_clamped: bool, **extra: Any) -> dict[str, Any]:
    """summary.json of one vehicle's mission, with the keys ``auvsampler sim`` writes.

    Top-level metrics describe the vehicle's onboard model (its own and its peers' cells: the
    map as this vehicle knows it); ``per_vehicle`` adds ``plan_restarts``; ``extra`` keys are
    appended. Call it where the core lives (the worker thread).
    """
    name = vm.vehicle.name
    st = core.stats
    observations = core.model.observations
    own = {o.cell for o in observations if o.source == name}
    every = {o.cell for o in observations}
    by_source: dict[str, int] = {}
    for o in observations:
        if o.source != name:
            by_source[o.source] = by_source.get(o.source, 0) + 1
    metrics = metrics_summary(metrics_rows, name)
    truth, prior, land = vm.fields.truth_c, vm.fields.prior_c, vm.grid.land
    wall = float(counters["wall_seconds"])
    return {
        "scenario": vm.mission.name,
        "description": vm.mission.description,
        "data_file": str(vm.mission.data_path()),
        "seed": vm.mission.seed,
        "vehicles": [name],
        "communication": vm.mission.communication.mode,
        "sim_seconds": t_end_s,
        "wall_seconds": wall,
        "speedup_vs_real_time": round(t_end_s / max(wall, 1e-9), 1),
        "cells_sampled": len(every),
        "distance_m": round(st.distance_m, 1),
        "mae_prior": mae_c(truth, prior, land),
        "rmse_prior": rmse_c(truth, prior, land),
        **metrics,
        "truth_time_clamped": bool(vm.fields.truth_time_clamped),
        "sampling_time_clamped": bool(sampling_time_clamped),
        "messages_sent": counters["messages_sent"],
        "messages_lost": counters["messages_lost"],
        "per_vehicle": {name: {
            **metrics,
            "distance_m": round(st.distance_m, 1),
            "cells_sampled": len(own),
            "observations": st.own_cells,
            "samples": st.samples,
            "waypoints_reached": st.waypoints_reached,
            "decisions": st.decisions,
            "peer_cells_received": st.peer_cells_received,
            "planning_time_s": round(st.planning_time_s, 3),
            "stop_reason": stop_reason,
            "plan_restarts": counters.get("plan_restarts", 0),
        }},
        "peer_cells_by_source": by_source,
        "ocean_samples_missing": counters.get("ocean_samples_missing", 0),
        **extra,
    }
