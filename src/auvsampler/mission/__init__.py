"""The mission: its configuration laid out once (fields, per-vehicle settings, seed streams),
metrics and summaries, whichever vehicles drive it."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.mission.assembly import (
        STOP_MISSION_END,
        MissionSetup,
        VehicleSettings,
        build_core,
        mission_land,
        open_mission,
        open_truth_field,
    )
    from auvsampler.mission.config import (
        MAX_LAYERS,
        ConfigError,
        GridConfig,
        MissionConfig,
        TruthConfig,
        load_mission,
        mission_from_dict,
        mission_to_toml,
    )
    from auvsampler.mission.links import LinkModel
    from auvsampler.mission.metrics import layer_mae_c, mae_c, time_mean
    from auvsampler.mission.mission_fields import (
        MISSION_JSON,
        MISSION_NC,
        PRIORS,
        build_mission_fields,
        data_credit,
        default_starts,
        mission_grid,
        parse_time_posix_s,
        temperature_steps_c,
        write_mission,
    )
    from auvsampler.mission.ocean_time import OceanTime
    from auvsampler.mission.open_apart import open_mission_apart
    from auvsampler.mission.report import format_summary, truth_line
    from auvsampler.mission.runner import MissionRunner
    from auvsampler.mission.scenarios import (
        BASELINES,
        THESIS,
        load_scenario,
        scenario_names,
        scenario_path,
        seed_matters,
    )
    from auvsampler.mission.summary import fleet_summary, iso_utc, vehicle_mission_summary
    from auvsampler.mission.toml_text import dumps
    from auvsampler.mission.vehicle_runner import VehicleRunner

__all__ = [
    "BASELINES",
    "ConfigError",
    "GridConfig",
    "LinkModel",
    "MAX_LAYERS",
    "MISSION_JSON",
    "MISSION_NC",
    "MissionConfig",
    "MissionRunner",
    "MissionSetup",
    "OceanTime",
    "PRIORS",
    "STOP_MISSION_END",
    "THESIS",
    "TruthConfig",
    "VehicleRunner",
    "VehicleSettings",
    "build_core",
    "build_mission_fields",
    "data_credit",
    "default_starts",
    "dumps",
    "fleet_summary",
    "format_summary",
    "iso_utc",
    "layer_mae_c",
    "load_mission",
    "load_scenario",
    "mae_c",
    "mission_from_dict",
    "mission_grid",
    "mission_land",
    "mission_to_toml",
    "open_mission",
    "open_mission_apart",
    "open_truth_field",
    "parse_time_posix_s",
    "scenario_names",
    "scenario_path",
    "seed_matters",
    "temperature_steps_c",
    "time_mean",
    "truth_line",
    "vehicle_mission_summary",
    "write_mission",
]

__getattr__, __dir__ = public_names(__name__, __file__)
