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
from dataclasses import asdict, dataclass, field, replace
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
from auvsampler.mission.keys import TABLE_KEYS, TOP_KEYS, unknown_keys, unknown_keys_message
from auvsampler.mission.table_parse import (
    COMM_MODES,
    PRIOR_KINDS,
    TRUTH_SAMPLING,
    TableReader,
    optional_text,
    read_displacement,
    read_fleet_key,
    read_grid,
    read_metrics,
    read_sensor_faults,
    read_vehicle,
)
from auvsampler.mission.toml_text import dumps
from auvsampler.planner import PlannerConfig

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


def _mission_from_dict(raw: dict[str, Any], source: str, base_dir: Path | None) -> MissionConfig:
    unknown = unknown_keys(raw) if isinstance(raw, dict) else []
    if unknown:
        raise ConfigError(unknown_keys_message(unknown))
    top = TableReader(raw, "", TOP_KEYS)
    grid = read_grid(raw.get("grid"))
    data_t = TableReader(raw.get("data"), "data", TABLE_KEYS["data"])
    prior_raw = raw.get("prior", "model-mean")
    if isinstance(prior_raw, dict):
        prior_t = TableReader(prior_raw, "prior", TABLE_KEYS["prior"])
        prior = prior_t.text("kind", "model-mean", PRIOR_KINDS)
    else:
        prior = top.text("prior", "model-mean", PRIOR_KINDS)
    truth_t = TableReader(raw.get("truth"), "truth", TABLE_KEYS["truth"])
    truth = TruthConfig(
        time=truth_t.text("time", "last"),
        sampling=truth_t.text("sampling", "static", TRUTH_SAMPLING),
        start=truth_t.text("start", "first"),
        file=optional_text(truth_t, "file"),
        displace_m=read_displacement(truth_t.table.get("displace_m", [0.0, 0.0])),
    )
    truth.time_posix_s()
    truth.start_posix_s()
    data = DataConfig(data_t.text("file", "embedded"), optional_text(data_t, "prior_until"))
    data.prior_until_posix_s()
    sensor_t = TableReader(raw.get("sensor"), "sensor", TABLE_KEYS["sensor"])
    sensor = SensorConfig(
        sample_interval_s=sensor_t.number("sample_interval_s", 1.0, positive=True),
        noise_sd_c=sensor_t.number("noise_sd_c", 0.0, minimum=0.0),
        qc=sensor_t.flag("qc", True),
        faults=read_sensor_faults(sensor_t.table.get("faults")),
    )
    try:
        gp = GPConfig.from_dict(dict(raw.get("gp") or {}))
    except ValueError as exc:
        raise ConfigError(str(exc) if "gp" in str(exc) else f"gp: {exc}") from exc
    planner_table = raw.get("planner") or {}
    if not isinstance(planner_table, dict):
        raise ConfigError(f"planner must be a table, got {planner_table!r}")
    try:
        PlannerConfig.from_dict(dict(planner_table))
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    comm_t = TableReader(raw.get("communication"), "communication", TABLE_KEYS["communication"])
    comm = CommunicationConfig(
        mode=comm_t.text("mode", "perfect", COMM_MODES),
        loss_probability=comm_t.number("loss_probability", 0.0, minimum=0.0, maximum=1.0),
        latency_s=comm_t.number("latency_s", 0.0, minimum=0.0),
        range_m=comm_t.number("range_m", math.inf, positive=True, allow_inf=True),
        bytes_per_s=comm_t.number("bytes_per_s", math.inf, positive=True, allow_inf=True),
        surfacing_interval_s=comm_t.number("surfacing_interval_s", 0.0, minimum=0.0),
        bytes_per_cell=comm_t.integer("bytes_per_cell", 8, minimum=1),
        relay=comm_t.flag("relay", True),
        relay_after_periods=comm_t.number("relay_after_periods", 3.0, positive=True),
        **read_fleet_key(comm_t, base_dir),
    )
    out_t = TableReader(raw.get("output"), "output", TABLE_KEYS["output"])
    output = OutputConfig(
        metrics_interval_s=out_t.number("metrics_interval_s", 600.0, positive=True),
        snapshot_interval_s=out_t.number("snapshot_interval_s", 1800.0, positive=True),
        track_interval_s=out_t.number("track_interval_s", 10.0, positive=True),
    )
    metrics = read_metrics(raw.get("metrics"))
    vehicles_raw = raw.get("vehicles")
    if not isinstance(vehicles_raw, list) or not vehicles_raw:
        raise ConfigError("vehicles must be a non-empty array of [[vehicles]] tables")
    vehicles = tuple(read_vehicle(v, i, grid) for i, v in enumerate(vehicles_raw))
    names = [v.name for v in vehicles]
    if len(set(names)) != len(names):
        raise ConfigError(f"vehicles have repeated names: {names}")
    seed = top.integer("seed", 0, minimum=0)
    mission = MissionConfig(
        name=top.text("name", Path(source).stem if source else "mission"),
        description=top.text("description", ""),
        seed=seed,
        duration_h=top.number("duration_h", 13.0, positive=True),
        data=data,
        grid=grid,
        prior=prior,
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


def _drop_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_drop_none(v) for v in value if v is not None]
    return value


def mission_to_dict(mission: MissionConfig) -> dict[str, Any]:
    """The mission as a TOML-ready document, with every default filled in (the resolved config)."""
    vehicles = []
    for v in mission.vehicles:
        entry: dict[str, Any] = {
            "name": v.name,
            "start_cell": list(v.start_cell),
            "speed_m_s": v.speed_m_s,
            "depth_m": v.depth_m,
            "max_pitch_deg": v.max_pitch_deg,
            "start_time_s": v.start_time_s,
        }
        if v.first_waypoint is not None:
            entry["first_waypoint"] = list(v.first_waypoint)
        if v.preplanned is not None:
            entry["preplanned"] = v.preplanned
        if v.lawnmower_depth != "layer":
            entry["lawnmower_depth"] = v.lawnmower_depth
        entry["planner"] = mission.planner_config(v).to_dict()
        vehicles.append(entry)
    grid = asdict(mission.grid)
    if grid["centre"] != "centre":
        grid["centre"] = list(grid["centre"])
    if mission.grid.depths_m == (mission.grid.depth_m,):
        del grid["depths_m"]  # one layer: the file says it with depth_m alone
    else:
        grid["depths_m"] = list(grid["depths_m"])
    doc = {
        "name": mission.name,
        "description": mission.description,
        "seed": mission.seed,
        "duration_h": mission.duration_h,
        "data": {"file": str(mission.data_path()), "prior_until": mission.data.prior_until},
        "grid": grid,
        "prior": mission.prior,
        "truth": _truth_table(mission),
        "sensor": asdict(mission.sensor),
        "gp": asdict(mission.gp),
        "planner": mission.planner,
        "communication": {k: v for k, v in asdict(mission.communication).items()
                          if k != "fleet_key"},
        "output": asdict(mission.output),
        "metrics": asdict(mission.metrics),
        "vehicles": vehicles,
    }
    return _drop_none(doc)


def _truth_table(mission: MissionConfig) -> dict[str, Any]:
    """The resolved ``[truth]`` table: the file's absolute path, the displacement as a list
    (left out when the water is not moved)."""
    table = asdict(mission.truth)
    table["file"] = None if mission.truth.file is None else str(mission.truth_path())
    if mission.truth.displaced:
        table["displace_m"] = list(mission.truth.displace_m)
    else:
        del table["displace_m"]
    return table


def mission_to_toml(mission: MissionConfig) -> str:
    """The resolved mission as TOML text; :func:`load_mission` reads it back."""
    return dumps(mission_to_dict(mission))
