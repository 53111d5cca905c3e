"""The tables of a mission file and the keys each takes, read from their dataclasses, and a check
that reports every unknown key at once."""

from __future__ import annotations

from typing import Any

from auvsampler.gp import GPConfig
from auvsampler.mission.config_tables import (
    CommunicationConfig,
    DataConfig,
    GridConfig,
    HeaderConfig,
    MetricsConfig,
    OutputConfig,
    SensorConfig,
    TruthConfig,
    VehicleConfig,
)
from auvsampler.mission.sensor_faults import SensorFaults
from auvsampler.planner import PlannerConfig
from auvsampler.settings import table_keys

#: Each table of a mission file and its dataclass ("" the top level), in the file's order.
TABLES: dict[str, type] = {
    "": HeaderConfig,
    "data": DataConfig,
    "grid": GridConfig,
    "truth": TruthConfig,
    "sensor": SensorConfig,
    "sensor.faults": SensorFaults,
    "gp": GPConfig,
    "planner": PlannerConfig,
    "communication": CommunicationConfig,
    "output": OutputConfig,
    "metrics": MetricsConfig,
    "vehicles": VehicleConfig,
    "vehicles.planner": PlannerConfig,
}
TOP_KEYS = table_keys(HeaderConfig) | {name for name in TABLES if name and "." not in name}
VEHICLE_KEYS = table_keys(VehicleConfig)


def _known(table: str) -> frozenset[str]:
    return TOP_KEYS if table == "" else table_keys(TABLES[table])


def unknown_keys(raw: dict[str, Any]) -> dict[str, list[str]]:
    """Every key of a parsed mission file that its table does not know: table -> dotted names
    (table "" is the top level, "vehicles" every vehicle, "vehicles.planner" their planners)."""
    out: dict[str, list[str]] = {}

    def add(table: str, names: list[str]) -> None:
        if names:
            out.setdefault(table, []).extend(names)

    add("", [key for key in raw if key not in TOP_KEYS])
    for name in TABLES:
        if not name or name.startswith("vehicles"):
            continue
        table: Any = raw
        for part in name.split("."):
            table = table.get(part) if isinstance(table, dict) else None
        if isinstance(table, dict):
            add(name, [f"{name}.{key}" for key in table if key not in _known(name)])
    vehicles = raw.get("vehicles")
    for i, vehicle in enumerate(vehicles if isinstance(vehicles, list) else []):
        if not isinstance(vehicle, dict):
            continue
        add("vehicles", [f"vehicles[{i}].{key}" for key in vehicle if key not in VEHICLE_KEYS])
        planner = vehicle.get("planner")
        if isinstance(planner, dict):
            add("vehicles.planner", [f"vehicles[{i}].planner.{key}" for key in planner
                                     if key not in _known("vehicles.planner")])
    return out


def unknown_keys_message(unknown: dict[str, list[str]]) -> str:
    """One line naming every unknown key and what each of their tables takes."""
    names = [n for table in unknown.values() for n in table]
    takes = "; ".join(
        f"{'the top level' if table == '' else '[' + table + ']'} takes "
        f"{', '.join(sorted(_known(table)))}" for table in unknown)
    return f"unknown key{'s' if len(names) > 1 else ''} {', '.join(names)} ({takes})"
