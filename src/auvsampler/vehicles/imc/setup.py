"""One vehicle's share of a mission, from the mission laid out once
(:mod:`auvsampler.mission.assembly`), and the summary its actor writes."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from auvsampler.agent.aggregation import ClosedCell
from auvsampler.agent.core import DecisionCore
from auvsampler.gp.online import learned_summary
from auvsampler.grid import Cell, MissionGrid
from auvsampler.mission import assembly
from auvsampler.mission.assembly import MissionSetup, VehicleSettings, open_mission
from auvsampler.mission.config import MissionConfig, VehicleConfig
from auvsampler.mission.metrics import mae_c, rmse_c
from auvsampler.mission.premission import MissionFields
from auvsampler.mission.summary import metrics_summary, model_metrics, vehicle_summary
from oceanserver import OceanField

_KEEP = object()


@dataclass
class VehicleMission:
    """A mission seen from one of its vehicles."""

    setup: MissionSetup
    settings: VehicleSettings

    @property
    def mission(self) -> MissionConfig:
        return self.setup.mission

    @property
    def vehicle(self) -> VehicleConfig:
        return self.setup.mission.vehicle(self.settings.name)

    @property
    def index(self) -> int:
        return self.settings.index

    @property
    def field(self) -> OceanField:
        return self.setup.field

    @property
    def fields(self) -> MissionFields:
        return self.setup.fields

    @property
    def grid(self) -> MissionGrid:
        return self.setup.grid

    @property
    def duration_s(self) -> float:
        return self.setup.duration_s


def prepare_vehicle_mission(mission: MissionConfig, vehicle_name: str,
                            duration_s: float | None = None) -> VehicleMission:
    """Open the mission (:func:`~auvsampler.mission.assembly.open_mission`) for one vehicle."""
    mission.vehicle(vehicle_name)  # an unknown vehicle is named before the field is opened
    setup = open_mission(mission, duration_s)
    return VehicleMission(setup, setup.vehicle(vehicle_name))


def build_core(vm: VehicleMission, *,
               on_cell: Callable[[ClosedCell], None] | None = None,
               on_decision: Callable[[dict[str, Any]], None] | None = None,
               start_cell: Cell | None = None, first_waypoint: Any = _KEEP,
               route_offset: int = 0, first_sequence: int = 0) -> DecisionCore:
    """The vehicle's decision core with its own GP (see
    :func:`~auvsampler.mission.assembly.build_core`)."""
    extra: dict[str, Any] = {} if first_waypoint is _KEEP else {"first_waypoint": first_waypoint}
    return assembly.build_core(vm.setup, vm.settings, on_cell=on_cell, on_decision=on_decision,
                               start_cell=start_cell, route_offset=route_offset,
                               first_sequence=first_sequence, **extra)


def metrics_row(vm: VehicleMission, model: Any, time_s: float, name: str, cells_sampled: int,
                distance_m: float) -> tuple[dict[str, Any], Any, Any]:
    """One metrics.csv row of a model against the truth, with its mean and sd grids."""
    mean, sd, m = model_metrics(vm.fields, model)
    return ({"time_s": float(time_s), "model": name, **m, "cells_sampled": int(cells_sampled),
             "distance_m": float(distance_m)}, mean, sd)


def mission_summary(vm: VehicleMission, core: DecisionCore, metrics_rows: Sequence[dict[str, Any]],
                    t_end_s: float, stop_reason: str, counters: dict[str, Any],
                    sampling_time_clamped: bool, **extra: Any) -> dict[str, Any]:
    """summary.json of one vehicle's mission, with the keys ``auvsampler sim`` writes.

    Top-level metrics describe the vehicle's onboard model (its own and its peers' cells: the
    map as this vehicle knows it); ``per_vehicle`` adds ``plan_restarts``; ``extra`` keys are
    appended. Call it where the core lives (the worker thread).
    """
    name = vm.settings.name
    observations = core.model.observations
    by_source: dict[str, int] = {}
    for o in observations:
        if o.source != name:
            by_source[o.source] = by_source.get(o.source, 0) + 1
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
        "cells_sampled": len({o.cell for o in observations}),
        "distance_m": round(core.stats.distance_m, 1),
        "mae_prior": mae_c(truth, prior, land),
        "rmse_prior": rmse_c(truth, prior, land),
        **metrics_summary(metrics_rows, name),
        "gp": {"kernel": vm.mission.gp.kernel, **learned_summary(core.model)},
        "truth_time_clamped": bool(vm.fields.truth_time_clamped),
        "sampling_time_clamped": bool(sampling_time_clamped),
        "messages_sent": counters["messages_sent"],
        "messages_lost": counters["messages_lost"],
        "per_vehicle": {name: {
            **vehicle_summary(core, metrics_rows, stop_reason),
            "plan_restarts": counters.get("plan_restarts", 0),
        }},
        "peer_cells_by_source": by_source,
        "ocean_samples_missing": counters.get("ocean_samples_missing", 0),
        **extra,
    }
