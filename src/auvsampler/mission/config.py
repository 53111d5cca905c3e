"""Mission and scenario files (TOML) as validated dataclasses.

A mission file has top-level keys ``name``, ``description``, ``seed``, ``duration_h`` and the
tables ``[data]``, ``[grid]``, ``[prior]``, ``[truth]``, ``[sensor]``, ``[gp]``, ``[planner]``,
``[communication]``, ``[output]`` and an array ``[[vehicles]]`` (each vehicle may carry its own
``[vehicles.planner]`` overrides). Every key is optional except the vehicles; unknown keys and bad
values raise :class:`ConfigError` naming the key, e.g. ``communication.loss_probability must be
within [0, 1], got 1.5``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from auvsampler.gp import GPConfig
from auvsampler.grid import MAX_SIDE_CELLS, Cell
from auvsampler.mission.keys import (
    TABLE_KEYS,
    TOP_KEYS,
    VEHICLE_KEYS,
    unknown_keys,
    unknown_keys_message,
)
from auvsampler.planner import PlannerConfig


class ConfigError(ValueError):
    """A mission file that cannot be used; the message names the file and the key."""


COMM_MODES = ("none", "perfect", "link")
PRIOR_KINDS = ("model-mean", "flat")
TRUTH_SAMPLING = ("static", "evolving")


@dataclass(frozen=True)
class DataConfig:
    """``[data]``: the ocean field. ``file = "embedded"`` is the shipped default."""

    file: str = "embedded"

    def path(self, base_dir: Path | None = None) -> Path:
        from auvsampler import default_data_file

        if self.file == "embedded":
            return default_data_file()
        p = Path(self.file).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        return p


@dataclass(frozen=True)
class GridConfig:
    """``[grid]``: the mission grid; ``centre`` is ``"centre"`` (of the data) or [lat, lon]."""

    centre: str | tuple[float, float] = "centre"
    nx: int = 50
    ny: int = 50
    cell_size_m: float = 200.0
    depth_m: float = 0.5

    @property
    def centre_latlon_deg(self) -> tuple[float, float] | None:
        return None if self.centre == "centre" else self.centre  # type: ignore[return-value]


@dataclass(frozen=True)
class TruthConfig:
    """``[truth]``: which time of the model is the truth, and how vehicles sample it.

    ``time`` is ``"last"`` (the file's last step) or an ISO-8601 UTC time. ``sampling`` is
    ``"static"`` (vehicles sample the truth field at ``time``) or ``"evolving"`` (they sample the
    model at ``start + mission time``; past the file's last step it holds the last step).
    """

    time: str = "last"
    sampling: str = "static"
    start: str = "first"

    def time_posix_s(self) -> float | None:
        return None if self.time == "last" else parse_utc(self.time, "truth.time")

    def start_posix_s(self) -> float | None:
        return None if self.start == "first" else parse_utc(self.start, "truth.start")


@dataclass(frozen=True)
class SensorConfig:
    """``[sensor]``: how often a vehicle samples and the noise added to each sample."""

    sample_interval_s: float = 1.0
    noise_sd_c: float = 0.0


@dataclass(frozen=True)
class CommunicationConfig:
    """``[communication]``: how vehicles share cells and destinations.

    ``mode = "none"``: nothing is shared. ``"perfect"``: everything arrives at once.
    ``"link"``: each message is lost with ``loss_probability``, arrives after ``latency_s``, only
    within ``range_m``, takes ``size / bytes_per_s`` to send, and only when both ends are at the
    surface, which happens every ``surfacing_interval_s`` (0: always connected).
    """

    mode: str = "perfect"
    loss_probability: float = 0.0
    latency_s: float = 0.0
    range_m: float = math.inf
    bytes_per_s: float = math.inf
    surfacing_interval_s: float = 0.0
    bytes_per_cell: int = 8


@dataclass(frozen=True)
class OutputConfig:
    """``[output]``: how often metrics and GP snapshots are recorded (simulated seconds)."""

    metrics_interval_s: float = 600.0
    snapshot_interval_s: float = 1800.0
    track_interval_s: float = 10.0


@dataclass(frozen=True)
class VehicleConfig:
    """One ``[[vehicles]]`` entry."""

    name: str
    start_cell: Cell
    speed_m_s: float = 1.6
    depth_m: float = 0.5
    first_waypoint: Cell | None = None
    planner_overrides: dict[str, Any] = field(default_factory=dict)
    start_time_s: float = 0.0
    preplanned: str | None = None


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
        import copy

        raw = copy.deepcopy(self.raw)
        for name, attr in (("seed", self.seed), ("duration_h", self.duration_h),
                           ("name", self.name)):
            raw[name] = attr
        raw.setdefault("data", {})["file"] = self.data.file
        parts = key.split(".")
        if not all(parts) or parts[0] not in _TOP_KEYS or parts[0] == "vehicles":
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


def parse_utc(text: str, key: str) -> float:
    """POSIX seconds of an ISO-8601 time (UTC when no offset is given)."""
    try:
        t = datetime.fromisoformat(str(text).replace("Z", "+00:00"))
    except ValueError as exc:
        raise ConfigError(f"{key} must be an ISO-8601 time, got {text!r}") from exc
    if t.tzinfo is None:
        t = t.replace(tzinfo=UTC)
    return t.timestamp()


# -- parsing -----------------------------------------------------------------------------------
_TOP_KEYS = TOP_KEYS


class _Table:
    """Typed, key-checked access to one TOML table; errors name ``prefix.key``."""

    def __init__(self, table: Any, prefix: str, allowed: frozenset[str]) -> None:
        if table is None:
            table = {}
        if not isinstance(table, dict):
            raise ConfigError(f"{prefix} must be a table, got {table!r}")
        self.table = table
        self.prefix = prefix
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise ConfigError(f"unknown key{'s' if len(unknown) > 1 else ''} "
                              f"{', '.join(self.name(k) for k in unknown)} (known keys: "
                              f"{', '.join(sorted(allowed))})")

    def name(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def number(self, key: str, default: float, *, minimum: float | None = None,
               maximum: float | None = None, positive: bool = False,
               allow_inf: bool = False) -> float:
        value = self.table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{self.name(key)} must be a number, got {value!r}")
        value = float(value)
        if math.isnan(value):
            raise ConfigError(f"{self.name(key)} must be a number, got nan")
        if math.isinf(value) and not allow_inf:
            raise ConfigError(f"{self.name(key)} must be a finite number, got {value:g}")
        if positive and not value > 0:
            raise ConfigError(f"{self.name(key)} must be > 0, got {value:g}")
        if minimum is not None and value < minimum:
            raise ConfigError(f"{self.name(key)} must be >= {minimum:g}, got {value:g}")
        if maximum is not None and value > maximum:
            raise ConfigError(f"{self.name(key)} must be <= {maximum:g}, got {value:g}")
        return value

    def integer(self, key: str, default: int, *, minimum: int | None = None,
                maximum: int | None = None) -> int:
        value = self.table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{self.name(key)} must be a whole number, got {value!r}")
        if minimum is not None and value < minimum:
            raise ConfigError(f"{self.name(key)} must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise ConfigError(f"{self.name(key)} must be <= {maximum}, got {value}")
        return value

    def text(self, key: str, default: str, choices: tuple[str, ...] | None = None) -> str:
        value = self.table.get(key, default)
        if not isinstance(value, str):
            raise ConfigError(f"{self.name(key)} must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise ConfigError(
                f"{self.name(key)} must be one of {', '.join(choices)}, got {value!r}"
            )
        return value

    def cell(self, key: str, default: Cell | None) -> Cell | None:
        value = self.table.get(key, default)
        if value is None:
            return None
        if (
            not isinstance(value, list | tuple)
            or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        ):
            raise ConfigError(
                f"{self.name(key)} must be a cell [ix, iy] of whole numbers, got {value!r}"
            )
        return (int(value[0]), int(value[1]))


def _grid(table: Any) -> GridConfig:
    t = _Table(table, "grid", TABLE_KEYS["grid"])
    centre_raw = t.table.get("centre", "centre")
    if centre_raw == "centre":
        centre: str | tuple[float, float] = "centre"
    elif (
        isinstance(centre_raw, list)
        and len(centre_raw) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in centre_raw)
    ):
        lat, lon = float(centre_raw[0]), float(centre_raw[1])
        if not (-90 < lat < 90 and -180 <= lon <= 360):
            raise ConfigError(f"grid.centre must be [lat, lon] in degrees, got {centre_raw!r}")
        centre = (lat, lon)
    else:
        raise ConfigError(f'grid.centre must be "centre" or [lat, lon], got {centre_raw!r}')
    return GridConfig(
        centre=centre,
        nx=t.integer("nx", 50, minimum=2, maximum=MAX_SIDE_CELLS),
        ny=t.integer("ny", 50, minimum=2, maximum=MAX_SIDE_CELLS),
        cell_size_m=t.number("cell_size_m", 200.0, positive=True),
        depth_m=t.number("depth_m", 0.5, minimum=0.0),
    )


def _vehicle(table: Any, index: int, grid: GridConfig) -> VehicleConfig:
    prefix = f"vehicles[{index}]"
    t = _Table(table, prefix, VEHICLE_KEYS)
    if "name" not in t.table:
        raise ConfigError(f"{prefix}.name is missing")
    name = t.text("name", "")
    if not name or any(c.isspace() for c in name):
        raise ConfigError(f"{prefix}.name must be a non-empty name without spaces, got {name!r}")
    if "start_cell" not in t.table:
        raise ConfigError(f"{prefix}.start_cell is missing")
    start = t.cell("start_cell", None)
    first = t.cell("first_waypoint", None)
    for key, cell in (("start_cell", start), ("first_waypoint", first)):
        if cell is not None and not (0 <= cell[0] < grid.nx and 0 <= cell[1] < grid.ny):
            raise ConfigError(
                f"{prefix}.{key} {list(cell)} is outside the {grid.nx} x {grid.ny} grid"
            )
    overrides = t.table.get("planner", {})
    if not isinstance(overrides, dict):
        raise ConfigError(f"{prefix}.planner must be a table, got {overrides!r}")
    preplanned = t.table.get("preplanned")
    if preplanned is not None and preplanned not in ("lawnmower",):
        raise ConfigError(f"{prefix}.preplanned must be \"lawnmower\", got {preplanned!r}")
    assert start is not None
    return VehicleConfig(
        name=name,
        start_cell=start,
        speed_m_s=t.number("speed_m_s", 1.6, positive=True, maximum=10.0),
        depth_m=t.number("depth_m", grid.depth_m, minimum=0.0),
        first_waypoint=first,
        planner_overrides=dict(overrides),
        start_time_s=t.number("start_time_s", 0.0, minimum=0.0),
        preplanned=preplanned,
    )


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
    top = _Table(raw, "", _TOP_KEYS)
    grid = _grid(raw.get("grid"))
    data_t = _Table(raw.get("data"), "data", TABLE_KEYS["data"])
    prior_raw = raw.get("prior", "model-mean")
    if isinstance(prior_raw, dict):
        prior_t = _Table(prior_raw, "prior", TABLE_KEYS["prior"])
        prior = prior_t.text("kind", "model-mean", PRIOR_KINDS)
    else:
        prior = top.text("prior", "model-mean", PRIOR_KINDS)
    truth_t = _Table(raw.get("truth"), "truth", TABLE_KEYS["truth"])
    truth = TruthConfig(
        time=truth_t.text("time", "last"),
        sampling=truth_t.text("sampling", "static", TRUTH_SAMPLING),
        start=truth_t.text("start", "first"),
    )
    truth.time_posix_s()
    truth.start_posix_s()
    sensor_t = _Table(raw.get("sensor"), "sensor", TABLE_KEYS["sensor"])
    sensor = SensorConfig(
        sample_interval_s=sensor_t.number("sample_interval_s", 1.0, positive=True),
        noise_sd_c=sensor_t.number("noise_sd_c", 0.0, minimum=0.0),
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
    comm_t = _Table(raw.get("communication"), "communication", TABLE_KEYS["communication"])
    comm = CommunicationConfig(
        mode=comm_t.text("mode", "perfect", COMM_MODES),
        loss_probability=comm_t.number("loss_probability", 0.0, minimum=0.0, maximum=1.0),
        latency_s=comm_t.number("latency_s", 0.0, minimum=0.0),
        range_m=comm_t.number("range_m", math.inf, positive=True, allow_inf=True),
        bytes_per_s=comm_t.number("bytes_per_s", math.inf, positive=True, allow_inf=True),
        surfacing_interval_s=comm_t.number("surfacing_interval_s", 0.0, minimum=0.0),
        bytes_per_cell=comm_t.integer("bytes_per_cell", 8, minimum=1),
    )
    out_t = _Table(raw.get("output"), "output", TABLE_KEYS["output"])
    output = OutputConfig(
        metrics_interval_s=out_t.number("metrics_interval_s", 600.0, positive=True),
        snapshot_interval_s=out_t.number("snapshot_interval_s", 1800.0, positive=True),
        track_interval_s=out_t.number("track_interval_s", 10.0, positive=True),
    )
    vehicles_raw = raw.get("vehicles")
    if not isinstance(vehicles_raw, list) or not vehicles_raw:
        raise ConfigError("vehicles must be a non-empty array of [[vehicles]] tables")
    vehicles = tuple(_vehicle(v, i, grid) for i, v in enumerate(vehicles_raw))
    names = [v.name for v in vehicles]
    if len(set(names)) != len(names):
        raise ConfigError(f"vehicles have repeated names: {names}")
    seed = top.integer("seed", 0, minimum=0)
    mission = MissionConfig(
        name=top.text("name", Path(source).stem if source else "mission"),
        description=top.text("description", ""),
        seed=seed,
        duration_h=top.number("duration_h", 13.0, positive=True),
        data=DataConfig(data_t.text("file", "embedded")),
        grid=grid,
        prior=prior,
        truth=truth,
        sensor=sensor,
        gp=gp,
        planner=dict(planner_table),
        communication=comm,
        output=output,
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
    from dataclasses import asdict

    vehicles = []
    for v in mission.vehicles:
        entry: dict[str, Any] = {
            "name": v.name,
            "start_cell": list(v.start_cell),
            "speed_m_s": v.speed_m_s,
            "depth_m": v.depth_m,
            "start_time_s": v.start_time_s,
        }
        if v.first_waypoint is not None:
            entry["first_waypoint"] = list(v.first_waypoint)
        if v.preplanned is not None:
            entry["preplanned"] = v.preplanned
        entry["planner"] = mission.planner_config(v).to_dict()
        vehicles.append(entry)
    grid = asdict(mission.grid)
    if grid["centre"] != "centre":
        grid["centre"] = list(grid["centre"])
    doc = {
        "name": mission.name,
        "description": mission.description,
        "seed": mission.seed,
        "duration_h": mission.duration_h,
        "data": {"file": str(mission.data_path())},
        "grid": grid,
        "prior": mission.prior,
        "truth": asdict(mission.truth),
        "sensor": asdict(mission.sensor),
        "gp": asdict(mission.gp),
        "planner": mission.planner,
        "communication": asdict(mission.communication),
        "output": asdict(mission.output),
        "vehicles": vehicles,
    }
    return _drop_none(doc)


def mission_to_toml(mission: MissionConfig) -> str:
    """The resolved mission as TOML text; :func:`load_mission` reads it back."""
    from auvsampler.mission.toml_text import dumps

    return dumps(mission_to_dict(mission))
