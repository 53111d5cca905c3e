"""A whole mission as a validated dataclass, read from a parsed TOML document, and its resolved
form as TOML.

A mission file has top-level keys ``name``, ``description``, ``seed``, ``duration_h`` and the
tables ``[data]``, ``[grid]``, ``[prior]``, ``[truth]``, ``[sensor]``, ``[gp]``, ``[planner]``,
``[communication]``, ``[output]`` and an array ``[[vehicles]]`` (each vehicle may carry its own
``[vehicles.planner]`` overrides). Every key is optional except the vehicles.
:func:`load_mission` reads a file (:func:`mission_from_dict` a parsed document; each table is
read by :mod:`auvsampler.mission.table_parse` into its dataclass of
:mod:`auvsampler.mission.config_tables`); :func:`mission_to_toml` writes a mission with every
default filled in, which :func:`load_mission` reads back. Unknown keys and bad values raise
:class:`ConfigError` naming the key; :func:`load_mission` adds the file's name.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field, replace
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

from auvsampler.gp import GPConfig
from auvsampler.mission.config_tables import (
    MAX_LAYERS,
    CommunicationConfig,
    ConfigError,
    DataConfig,
    GridConfig,
    MetricsConfig,
    OutputConfig,
    SensorConfig,
    TruthConfig,
    VehicleConfig,
    parse_utc,
)
from auvsampler.mission.keys import TABLES, TOP_KEYS, unknown_keys, unknown_keys_message
from auvsampler.mission.table_parse import read_communication, read_grid, read_vehicle
from auvsampler.mission.toml_text import dumps
from auvsampler.planner import PlannerConfig
from auvsampler.settings import read_settings, settings_dict, table_keys

#: The tables' names, kept importable from here where every caller has found them.
__all__ = [
    "MAX_LAYERS",
    "CommunicationConfig",
    "ConfigError",
    "DataConfig",
    "GridConfig",
    "MetricsConfig",
    "MissionConfig",
    "OutputConfig",
    "SensorConfig",
    "TruthConfig",
    "VehicleConfig",
    "load_mission",
    "mission_from_dict",
    "mission_to_dict",
    "mission_to_toml",
    "parse_utc",
]


@dataclass(frozen=True)
class MissionConfig:
    """A whole mission: everything ``auvsampler sim`` and ``auvsampler run`` need."""

    name: str
    vehicles: tuple[VehicleConfig, ...]
    description: str = ""
    seed: int = 0
    duration_h: float = 13.0
    data: DataConfig = DataConfig()
    grid: GridConfig = GridConfig()
    prior: str = "model-mean"
    truth: TruthConfig = TruthConfig()
    sensor: SensorConfig = SensorConfig()
    gp: GPConfig = field(default_factory=GPConfig)
    planner: dict[str, Any] = field(default_factory=dict)
    communication: CommunicationConfig = CommunicationConfig()
    output: OutputConfig = OutputConfig()
    metrics: MetricsConfig = MetricsConfig()
    source: str = ""
    base_dir: Path | None = None
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def vehicle(self, name: str) -> VehicleConfig:
        for v in self.vehicles:
            if v.name == name:
                return v
        known = ", ".join(v.name for v in self.vehicles)
        raise ConfigError(f"mission {self.name!r} has no vehicle {name!r} (it has: {known})")

    def planner_config(self, vehicle: VehicleConfig) -> PlannerConfig:
        """The vehicle's planner: the mission's ``[planner]`` with its overrides merged over."""
        defaults = {"noise_var_c2": self.gp.noise_var_c2}
        try:
            return PlannerConfig.from_tables(defaults, self.planner, vehicle.planner_overrides)
        except ValueError as exc:
            where = self.source or self.name
            raise ConfigError(f"{where}: vehicle {vehicle.name!r}: {exc}") from exc

    def data_path(self) -> Path:
        return self.data.path(self.base_dir)

    def truth_path(self) -> Path:
        """The file of the water the vehicles sample (the ``[data]`` file unless
        ``[truth] file`` names another)."""
        return self.truth.path(self.base_dir) or self.data_path()

    def with_overrides(
        self,
        *,
        data_file: str | None = None,
        duration_h: float | None = None,
        seed: int | None = None,
    ) -> MissionConfig:
        """A copy with the command line's overrides applied."""
        out = self
        if data_file is not None:
            out = replace(out, data=DataConfig(str(Path(data_file).expanduser().resolve())))
        if duration_h is not None:
            if not (duration_h > 0 and math.isfinite(duration_h)):
                raise ConfigError(f"--hours must be a finite number of hours > 0, got "
                                  f"{duration_h}")
            out = replace(out, duration_h=float(duration_h))
        if seed is not None:
            if int(seed) < 0:
                raise ConfigError(f"--seed must be a whole number >= 0, got {seed}")
            out = replace(out, seed=int(seed))
        return out

    def with_setting(self, key: str, value: Any) -> MissionConfig:
        """A copy with one dotted key of the mission file set (``planner.objective``,
        ``communication.loss_probability``, ``duration_h``, ...), validated like the file.

        A ``planner.*`` key is set for the whole fleet: vehicles' own overrides of it go.
        """
        raw = copy.deepcopy(self.raw)
        for name, attr in (("seed", self.seed), ("duration_h", self.duration_h),
                           ("name", self.name)):
            raw[name] = attr
        raw.setdefault("data", {})["file"] = self.data.file
        if self.truth.file is not None:
            raw.setdefault("truth", {})["file"] = str(self.truth_path())
        parts = key.split(".")
        if not all(parts) or parts[0] not in TOP_KEYS or parts[0] == "vehicles":
            raise ConfigError(f"cannot set {key!r}: use a key of the mission file such as "
                              "planner.objective or communication.loss_probability")
        table = raw
        for part in parts[:-1]:
            nxt = table.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"cannot set {key!r}: {part} is not a table")
            table = nxt
        table[parts[-1]] = value
        if parts[0] == "planner" and len(parts) == 2:
            for vehicle in raw.get("vehicles", []):
                vehicle.get("planner", {}).pop(parts[1], None)
        return mission_from_dict(raw, source=self.source, base_dir=self.base_dir)


def mission_from_dict(raw: dict[str, Any], source: str = "", base_dir: Path | None = None
                      ) -> MissionConfig:
    """Validate a parsed TOML document; raises :class:`ConfigError` naming the bad key."""
    where = f"{source}: " if source else ""
    try:
        return _mission_from_dict(raw, source, base_dir)
    except ConfigError as exc:
        raise ConfigError(f"{where}{exc}") from None


@cache
def default_tables() -> dict[str, Any]:
    """The tables of the ``default`` scenario, which a mission file that leaves a table out
    takes whole (its ``[gp]`` and ``[planner]`` above all)."""
    text = (files("auvsampler") / "scenarios" / "default.toml").read_text(encoding="utf-8")
    return {key: value for key, value in tomllib.loads(text).items()
            if isinstance(value, dict)}


def _mission_from_dict(raw: dict[str, Any], source: str, base_dir: Path | None) -> MissionConfig:
    if not isinstance(raw, dict):
        raise ConfigError(f"a mission must be a table of keys, got {raw!r}")
    unknown = unknown_keys(raw)
    if unknown:
        raise ConfigError(unknown_keys_message(unknown))
    doc = {**copy.deepcopy({k: v for k, v in default_tables().items() if k not in raw}), **raw}
    header = TABLES[""]
    top = read_settings(header, {k: doc[k] for k in table_keys(header) if k in doc},
                        "", defaults={"name": Path(source).stem if source else "mission"})
    grid = read_grid(doc.get("grid"))
    truth = read_settings(TABLES["truth"], doc.get("truth"), "truth")
    data = read_settings(TABLES["data"], doc.get("data"), "data")
    sensor = read_settings(TABLES["sensor"], doc.get("sensor"), "sensor")
    gp = GPConfig.from_dict(dict(doc.get("gp") or {}))
    planner_table = doc.get("planner") or {}
    if not isinstance(planner_table, dict):
        raise ConfigError(f"planner must be a table, got {planner_table!r}")
    PlannerConfig.from_dict(dict(planner_table))
    comm = read_communication(doc.get("communication"), base_dir)
    output = read_settings(TABLES["output"], doc.get("output"), "output")
    metrics = read_settings(TABLES["metrics"], doc.get("metrics"), "metrics")
    vehicles_raw = doc.get("vehicles")
    if not isinstance(vehicles_raw, list) or not vehicles_raw:
        raise ConfigError("vehicles must be a non-empty array of [[vehicles]] tables")
    vehicles = tuple(read_vehicle(v, i, grid) for i, v in enumerate(vehicles_raw))
    names = [v.name for v in vehicles]
    if len(set(names)) != len(names):
        raise ConfigError(f"vehicles have repeated names: {names}")
    mission = MissionConfig(
        name=top.name,
        description=top.description,
        seed=top.seed,
        duration_h=top.duration_h,
        data=data,
        grid=grid,
        prior=top.prior,
        truth=truth,
        sensor=sensor,
        gp=gp,
        planner=dict(planner_table),
        communication=comm,
        output=output,
        metrics=metrics,
        vehicles=vehicles,
        source=source,
        base_dir=base_dir,
        raw=raw,
    )
    for v in vehicles:
        mission.planner_config(v)
    return mission


def load_mission(path: str | Path) -> MissionConfig:
    """Read and validate a mission TOML file."""
    p = Path(path).expanduser()
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"mission file {p} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read mission file {p}: {exc}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return mission_from_dict(raw, source=str(p), base_dir=p.parent.resolve())


def mission_to_dict(mission: MissionConfig) -> dict[str, Any]:
    """The mission as a TOML-ready document, with every default filled in (the resolved config):
    each table written by its fields (:func:`~auvsampler.settings.settings_dict`), paths
    absolute, each vehicle's planner resolved."""
    vehicles = []
    for v in mission.vehicles:
        entry = settings_dict(v)
        entry["planner"] = mission.planner_config(v).to_dict()
        vehicles.append(entry)
    grid = settings_dict(mission.grid)
    if mission.grid.depths_m == (mission.grid.depth_m,):
        del grid["depths_m"]  # one layer: the file says it with depth_m alone
    truth = settings_dict(mission.truth)
    if mission.truth.file is not None:
        truth["file"] = str(mission.truth_path())
    if not mission.truth.displaced:
        del truth["displace_m"]
    data = settings_dict(mission.data)
    data["file"] = str(mission.data_path())
    return {
        "name": mission.name,
        "description": mission.description,
        "seed": mission.seed,
        "duration_h": mission.duration_h,
        "data": data,
        "grid": grid,
        "prior": mission.prior,
        "truth": truth,
        "sensor": settings_dict(mission.sensor),
        "gp": settings_dict(mission.gp),
        "planner": _drop_none(mission.planner),
        "communication": settings_dict(mission.communication),
        "output": settings_dict(mission.output),
        "metrics": settings_dict(mission.metrics),
        "vehicles": vehicles,
    }


def _drop_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_drop_none(v) for v in value if v is not None]
    return value


def mission_to_toml(mission: MissionConfig) -> str:
    """The resolved mission as TOML text; :func:`load_mission` reads it back."""
    return dumps(mission_to_dict(mission))
