"""A mission laid out once, for whichever vehicles drive it.

:func:`open_mission` opens the ocean field, lays the grid, prior and truth, applies the
pre-mission GP fit and resolves every vehicle's settings (planner configuration or pre-planned
route, distance budget, start time, seed streams). :func:`build_core` turns one vehicle's
settings into its decision core. The fast simulator and the IMC actor both start here, so a
mission decides alike whichever vehicles move it.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np

from auvsampler.agent import ClosedCell, DecisionCore, PlausibleRange, PriorShiftFiling
from auvsampler.depth_profile import DepthPlan
from auvsampler.gp import FitResult, ModelBuilder, model_builder, resolve_fit
from auvsampler.grid import Cell, MissionGrid
from auvsampler.mission.config import ConfigError, MissionConfig
from auvsampler.mission.features import TruthFeatures
from auvsampler.mission.lawnmower import lawnmower_route, lawnmower_yoyo_m
from auvsampler.mission.mission_fields import (
    MissionFields,
    build_mission_fields,
    mission_grid,
    truth_land,
)
from auvsampler.model import MapModel
from auvsampler.planner import PlannerConfig, build_planner, check_layers_planned
from oceanserver import FieldFormatError, OceanField, open_field
from oceanserver.displaced import displaced

STOP_MISSION_END = "mission time over"
"""The stop reason of a vehicle still under way when the mission time is over."""
SENSOR_STREAM = 7
"""Seed-stream tag of a vehicle's sensor noise."""
LINK_STREAM = 11
"""Seed-stream tag of the losses on what a vehicle sends."""
FAULT_STREAM = 13
"""Seed-stream tag of a vehicle's sensor faults (``[sensor] faults``)."""
_KEEP = object()
_NETCDF_LOCK = threading.Lock()
"""HDF5 (under netCDF4) crashes when two threads open files at once: missions opened in one
process (actors in tests) take turns."""


def stream_seed(seed: int, vehicle_index: int, stream: int) -> tuple[int, int, int]:
    """The seed of one of a vehicle's random streams (the same on every transport)."""
    return (int(seed), int(vehicle_index), int(stream))


def stream_rng(seed: tuple[int, int, int]) -> np.random.Generator:
    """A generator for a seed from :func:`stream_seed`."""
    return np.random.default_rng(list(seed))


@dataclass(frozen=True)
class VehicleSettings:
    """Everything one vehicle's decision core is built from."""

    name: str
    index: int
    start_cell: Cell
    first_waypoint: Cell | None
    depth_m: float
    speed_m_s: float
    max_pitch_deg: float
    """Pitch limit while changing depth."""
    start_time_s: float
    """Mission seconds before the vehicle sets off (it neither samples nor moves before)."""
    budget_m: float
    """Distance budget: speed times the mission time left after the start."""
    planner: PlannerConfig | None
    """The planner configuration; None for a vehicle on a pre-planned route."""
    route: tuple[Cell, ...] | None
    """The pre-planned route (lawnmower); None for a planning vehicle."""
    sensor_seed: tuple[int, int, int]
    link_seed: tuple[int, int, int]
    route_yoyo_m: tuple[float, float] | None = None
    """The yo-yo (shallow, deep) of every leg of the pre-planned route; None: hold depth_m."""


def resolve_vehicles(mission: MissionConfig, grid: MissionGrid, duration_s: float
                     ) -> list[VehicleSettings]:
    """Each vehicle's settings, in the mission's vehicle order."""
    n = len(mission.vehicles)
    out = []
    for i, v in enumerate(mission.vehicles):
        budget_m = v.speed_m_s * max(0.0, duration_s - v.start_time_s)
        planner = route = route_yoyo_m = None
        if v.preplanned == "lawnmower":
            half = grid.ny // n
            rows = (i * half, grid.ny - 1 if i == n - 1 else (i + 1) * half - 1)
            route = tuple(lawnmower_route(grid, v.start_cell, rows, budget_m))
            route_yoyo_m = lawnmower_yoyo_m(grid.depths_m, v.lawnmower_depth)
        else:
            planner = mission.planner_config(v)
        out.append(VehicleSettings(
            name=v.name, index=i, start_cell=v.start_cell, first_waypoint=v.first_waypoint,
            depth_m=v.depth_m, speed_m_s=v.speed_m_s, max_pitch_deg=v.max_pitch_deg,
            start_time_s=v.start_time_s,
            budget_m=budget_m, planner=planner, route=route, route_yoyo_m=route_yoyo_m,
            sensor_seed=stream_seed(mission.seed, i, SENSOR_STREAM),
            link_seed=stream_seed(mission.seed, i, LINK_STREAM),
        ))
    return out


class TimedField(Protocol):
    """What the mission's runners use of its ocean file once laid out: its time axis."""

    @property
    def time_posix_s(self) -> np.ndarray: ...

    def close(self) -> None: ...


@dataclass
class MissionSetup:
    """A mission with its fields opened and its vehicles resolved."""

    mission: MissionConfig
    """The mission with the pre-mission GP fit (if any) applied."""
    field: OceanField | TimedField
    """The ocean field (the fast simulator samples it); a vehicle's actor keeps its times only
    (:mod:`auvsampler.mission.open_apart`)."""
    fields: MissionFields
    fit: FitResult | None
    """The pre-mission fit result; None without ``[gp] fit = true``."""
    duration_s: float
    vehicles: list[VehicleSettings]
    _model_builder: ModelBuilder | None = dataclasses.field(
        default=None, init=False, repr=False, compare=False)
    _features: TruthFeatures | None = dataclasses.field(
        default=None, init=False, repr=False, compare=False)
    _prior_sd_c: np.ndarray | None = dataclasses.field(
        default=None, init=False, repr=False, compare=False)

    @property
    def grid(self) -> MissionGrid:
        return self.fields.grid

    def vehicle(self, name: str) -> VehicleSettings:
        for v in self.vehicles:
            if v.name == name:
                return v
        raise ConfigError(f"no vehicle {name!r} in mission {self.mission.name!r}")

    @property
    def features(self) -> TruthFeatures:
        """The truth's front and excursion set, as ``[metrics]`` defines them (made once)."""
        if self._features is None:
            m, f = self.mission.metrics, self.fields
            self._features = TruthFeatures.of_truth(
                f.truth_c, f.map_land, self.grid.cell_size_m, front_fraction=m.front_fraction,
                excursion_threshold_c=m.excursion_threshold_c, excursion_side=m.excursion_side)
        return self._features

    def plausible_range(self) -> PlausibleRange:
        """The temperatures a measurement may take, from the forecast on the grid (its time
        steps and the prior)."""
        return PlausibleRange.of_forecast(self.fields.steps_c, self.fields.prior_c)

    def prior_sd_c(self) -> np.ndarray:
        """The map's sd before any measurement (the pre-mission hyperparameters), made once."""
        if self._prior_sd_c is None:
            self._prior_sd_c = self.model_builder()().sd_grid()
        return self._prior_sd_c

    def model_builder(self) -> ModelBuilder:
        """Makes a fresh GP on the mission prior (one per vehicle, one for the combined map);
        made once per mission, so a learning GP's pre-mission estimate is fitted once."""
        if self._model_builder is None:
            self._model_builder = model_builder(
                self.mission.gp, self.grid, self.fields.prior_c, self.fields.steps_c)
        return self._model_builder


def open_truth_field(mission: MissionConfig, forecast: OceanField) -> OceanField:
    """The water the mission's vehicles sample: ``[truth] file`` (``forecast`` itself when the
    truth is the ``[data]`` file), moved by ``[truth] displace_m``."""
    path = mission.truth.path(mission.base_dir)
    if path is None:
        water = forecast
    else:
        try:
            with _NETCDF_LOCK:
                water = open_field(path, mission.data.interpolation)
        except FieldFormatError as exc:
            raise ConfigError(f"truth.file: {exc}") from None
    return displaced(water, *mission.truth.displace_m)


def lay_out_fields(mission: MissionConfig, forecast: OceanField, truth: OceanField
                   ) -> MissionFields:
    """The mission's grid, forecast steps, prior and truth (:func:`build_mission_fields` with
    the mission's settings)."""
    g = mission.grid
    return build_mission_fields(
        forecast, nx=g.nx, ny=g.ny, cell_size_m=g.cell_size_m,
        centre_latlon_deg=g.centre_latlon_deg, depth_m=g.depth_m, prior=mission.prior,
        truth_time_posix_s=mission.truth.time_posix_s(), depths_m=g.depths_m,
        truth_field=None if truth is forecast else truth,
        prior_until_posix_s=mission.data.prior_until_posix_s(),
    )


def mission_land(mission: MissionConfig) -> np.ndarray:
    """The ``(nx, ny)`` land mask of the mission's grid (its first layer): land in the
    forecast or in the truth (:func:`open_mission` lays the same)."""
    with _NETCDF_LOCK:
        forecast = open_field(mission.data_path(), mission.data.interpolation)
    truth: OceanField = forecast
    try:
        truth = open_truth_field(mission, forecast)
        g = mission.grid
        grid = mission_grid(forecast, g.nx, g.ny, g.cell_size_m, g.centre_latlon_deg,
                            g.depths_m[0], depths_m=g.depths_m)
        land = grid.layer_land.copy()
        if truth is not forecast:
            t = mission.truth.time_posix_s()
            land |= truth_land(truth, grid, float(truth.time_posix_s[-1]) if t is None else t)
        return land[0]
    finally:
        _close(forecast, truth)


def open_mission(mission: MissionConfig, duration_s: float | None = None, *,
                 stage: Callable[[str], None] | None = None) -> MissionSetup:
    """Open the mission's field, lay its grid, prior and truth, fit the GP (``[gp] fit``) and
    resolve its vehicles; a vehicle starting on land or a non-positive duration is refused.
    ``stage`` is told each step in words as it begins (for a progress line).

    The setup's ``field`` is the water the vehicles sample (the truth's file, moved as
    ``[truth] displace_m`` says); the forecast is read for the layout only."""
    say = stage or (lambda _: None)
    say(f"opening {mission.data_path().name}")
    with _NETCDF_LOCK:
        forecast = open_field(mission.data_path(), mission.data.interpolation)
    field: OceanField = forecast
    try:
        field = open_truth_field(mission, forecast)
        g = mission.grid
        layers = "" if len(g.depths_m) == 1 else f" in {len(g.depths_m)} layers"
        say(f"laying out the {g.nx} x {g.ny} grid{layers}: land, prior and truth")
        fields = lay_out_fields(mission, forecast, field)
    except BaseException:
        _close(forecast, field)
        raise
    if getattr(field, "wrapped", field) is not forecast:
        forecast.close()  # the forecast is read for the layout only
    if mission.gp.fit:
        say("fitting the GP's hyperparameters to the ocean model")
    gp, fit = resolve_fit(mission.gp, fields.grid, fields.steps_c, mission.prior)
    try:
        gp.check_grid(fields.grid)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    mission = replace(mission, gp=gp)
    for v in mission.vehicles:
        if fields.grid.land[v.start_cell]:
            raise ConfigError(f"vehicle {v.name!r} starts on land at cell {list(v.start_cell)}")
    duration = mission.duration_h * 3600.0 if duration_s is None else float(duration_s)
    if not duration > 0:
        raise ConfigError(f"mission duration must be positive, got {duration} s")
    vehicles = resolve_vehicles(mission, fields.grid, duration)
    for settings in vehicles:
        if settings.planner is not None:
            try:
                check_layers_planned(settings.planner, fields.grid)
            except ValueError as exc:
                raise ConfigError(f"vehicle {settings.name!r}: {exc}") from exc
    return MissionSetup(mission, field, fields, fit, duration, vehicles)


def _close(*fields: OceanField) -> None:
    for f in {id(getattr(f, "wrapped", f)): getattr(f, "wrapped", f) for f in fields}.values():
        f.close()


def build_core(setup: MissionSetup, vehicle: VehicleSettings, *, model: MapModel | None = None,
               on_cell: Callable[[ClosedCell], None] | None = None,
               on_decision: Callable[[dict[str, Any]], None] | None = None,
               start_cell: Cell | None = None, first_waypoint: Any = _KEEP,
               first_depth_plan: DepthPlan | None = None,
               route_offset: int = 0, first_sequence: int = 0) -> DecisionCore:
    """The vehicle's decision core with its planner (or route) and a GP (a fresh one on the
    mission prior unless ``model`` is given: vehicles on a perfect link share one).

    ``start_cell``/``first_waypoint`` default to the vehicle's; a resumed vehicle passes where
    it is, the waypoint it was driving to and that leg's ``first_depth_plan``.
    ``route_offset`` skips route steps already taken.
    """
    grid, v = setup.grid, vehicle
    planner = route = None
    if v.route is not None:
        route = list(v.route[route_offset:])
    else:
        assert v.planner is not None
        gated = v.planner.pull_gate != "none"
        planner = build_planner(v.planner, grid, v.index, len(setup.vehicles),
                                steps_c=setup.fields.steps_c, prior_c=setup.fields.prior_c,
                                prior_sd_c=setup.prior_sd_c() if gated else None,
                                max_pitch_deg=v.max_pitch_deg)
    return DecisionCore(
        name=v.name, grid=grid, model=setup.model_builder()() if model is None else model,
        planner=planner, depth_m=v.depth_m, speed_m_s=v.speed_m_s,
        noise_var_c2=setup.mission.gp.noise_var_c2,
        sample_noise_var_c2=setup.mission.gp.sample_noise_var_c2,
        start_cell=v.start_cell if start_cell is None else start_cell,
        first_waypoint=v.first_waypoint if first_waypoint is _KEEP else first_waypoint,
        first_depth_plan=first_depth_plan,
        distance_budget_m=v.budget_m, route=route, on_cell=on_cell, on_decision=on_decision,
        first_sequence=first_sequence, route_yoyo_m=v.route_yoyo_m,
        filing=layer_filing(setup),
        shift_to_cell_centre=setup.mission.gp.shift_to_cell_centre,
    )


def layer_filing(setup: MissionSetup) -> PriorShiftFiling | None:
    """How the mission's vehicles file samples between depth layers (None: as measured, and
    always on a grid of one layer)."""
    gp = setup.mission.gp
    shift = gp.between_layers == "prior-shift"
    if setup.grid.n_layers == 1 or (not shift and gp.layer_band_m is None):
        return None
    return PriorShiftFiling(setup.grid.depths_m, setup.fields.prior_c, shift=shift,
                            band_m=gp.layer_band_m)
