"""The keys a mission file may hold, table by table, and a check that reports every unknown one."""

from __future__ import annotations

import dataclasses
from typing import Any

TOP_KEYS = frozenset({
    "name", "description", "seed", "duration_h", "data", "grid", "prior", "truth", "sensor", "gp",
    "planner", "communication", "output", "metrics", "vehicles",
})
TABLE_KEYS: dict[str, frozenset[str]] = {
    "data": frozenset({"file", "prior_until"}),
    "grid": frozenset({"centre", "nx", "ny", "cell_size_m", "depth_m", "depths_m"}),
    "prior": frozenset({"kind"}),
    "truth": frozenset({"time", "sampling", "start", "file", "displace_m"}),
    "sensor": frozenset({"sample_interval_s", "noise_sd_c", "qc", "faults"}),
    "sensor.faults": frozenset({"spike_rate", "spike_size_c", "stuck_s", "stuck_start_s",
                                "dropout_rate", "drift_c_per_h"}),
    "communication": frozenset({"mode", "loss_probability", "latency_s", "range_m", "bytes_per_s",
                                "surfacing_interval_s", "bytes_per_cell", "relay",
                                "relay_after_periods", "fleet_key", "fleet_key_file"}),
    "output": frozenset({"metrics_interval_s", "snapshot_interval_s", "track_interval_s"}),
    "metrics": frozenset({"hotspot_fraction", "front_fraction", "excursion_threshold_c",
                          "excursion_side"}),
}
VEHICLE_KEYS = frozenset({"name", "start_cell", "speed_m_s", "depth_m", "max_pitch_deg",
                          "first_waypoint", "planner", "start_time_s", "preplanned",
                          "lawnmower_depth"})


def _settings_keys(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(cls))


def _known_tables() -> dict[str, frozenset[str]]:
    from auvsampler.gp import GPConfig
    from auvsampler.planner import PlannerConfig

    return {**TABLE_KEYS, "gp": _settings_keys(GPConfig), "planner": _settings_keys(PlannerConfig)}


def unknown_keys(raw: dict[str, Any]) -> dict[str, list[str]]:
    """Every key of a parsed mission file that its table does not know: table -> dotted names
    (table "" is the top level, "vehicles" every vehicle, "vehicles.planner" their planners)."""
    tables = _known_tables()
    out: dict[str, list[str]] = {}

    def add(table: str, names: list[str]) -> None:
        if names:
            out.setdefault(table, []).extend(names)

    add("", [key for key in raw if key not in TOP_KEYS])
    for name, known in tables.items():
        table = raw.get(name)
        if isinstance(table, dict):
            add(name, [f"{name}.{key}" for key in table if key not in known])
    vehicles = raw.get("vehicles")
    for i, vehicle in enumerate(vehicles if isinstance(vehicles, list) else []):
        if not isinstance(vehicle, dict):
            continue
        add("vehicles", [f"vehicles[{i}].{key}" for key in vehicle if key not in VEHICLE_KEYS])
        planner = vehicle.get("planner")
        if isinstance(planner, dict):
            add("vehicles.planner", [f"vehicles[{i}].planner.{key}" for key in planner
                                     if key not in tables["planner"]])
    return out


def unknown_keys_message(unknown: dict[str, list[str]]) -> str:
    """One line naming every unknown key and what each of their tables takes."""
    tables = _known_tables()
    known = {"": TOP_KEYS, "vehicles": VEHICLE_KEYS, "vehicles.planner": tables["planner"],
             **tables}
    names = [n for table in unknown.values() for n in table]
    takes = "; ".join(
        f"{'the top level' if table == '' else '[' + table + ']'} takes "
        f"{', '.join(sorted(known[table]))}" for table in unknown)
    return f"unknown key{'s' if len(names) > 1 else ''} {', '.join(names)} ({takes})"
