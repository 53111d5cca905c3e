"""One table of a mission file read key by key into its dataclass
(:mod:`auvsampler.mission.config_tables`).

Unknown keys and bad values raise :class:`ConfigError` naming the key, e.g.
``communication.loss_probability must be within [0, 1], got 1.5``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from auvsampler.grid import MAX_SIDE_CELLS, Cell
from auvsampler.mission.config_tables import (
    MAX_LAYERS,
    ConfigError,
    GridConfig,
    MetricsConfig,
    VehicleConfig,
)
from auvsampler.mission.keys import TABLE_KEYS, VEHICLE_KEYS
from auvsampler.mission.lawnmower import LAWNMOWER_DEPTHS
from auvsampler.mission.sensor_faults import SensorFaults

COMM_MODES = ("none", "perfect", "link")
PRIOR_KINDS = ("model-mean", "flat")
TRUTH_SAMPLING = ("static", "evolving")
EXCURSION_SIDES = ("above", "below")


class TableReader:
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

    def flag(self, key: str, default: bool) -> bool:
        value = self.table.get(key, default)
        if not isinstance(value, bool):
            raise ConfigError(f"{self.name(key)} must be true or false, got {value!r}")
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


def read_grid(table: Any) -> GridConfig:
    t = TableReader(table, "grid", TABLE_KEYS["grid"])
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
    depths = _layer_depths(t.table.get("depths_m"))
    default_depth_m = 0.5 if depths is None else depths[0]
    depth_m = t.number("depth_m", default_depth_m, minimum=0.0)
    if depths is not None and depth_m not in depths:
        raise ConfigError(f"grid.depth_m {depth_m:g} is not one of grid.depths_m "
                          f"{[float(d) for d in depths]} (give one of them, or leave it out: "
                          "the shallowest)")
    return GridConfig(
        centre=centre,
        nx=t.integer("nx", 50, minimum=2, maximum=MAX_SIDE_CELLS),
        ny=t.integer("ny", 50, minimum=2, maximum=MAX_SIDE_CELLS),
        cell_size_m=t.number("cell_size_m", 200.0, positive=True),
        depth_m=depth_m,
        depths_m=(depth_m,) if depths is None else depths,
    )


def _layer_depths(value: Any) -> tuple[float, ...] | None:
    """``grid.depths_m`` checked: strictly increasing finite depths >= 0, 1 to MAX_LAYERS."""
    if value is None:
        return None
    if (not isinstance(value, list) or not value
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise ConfigError(f"grid.depths_m must be a non-empty list of depths in metres, got "
                          f"{value!r}")
    depths = tuple(float(v) for v in value)
    if len(depths) > MAX_LAYERS:
        raise ConfigError(f"grid.depths_m has {len(depths)} layers; at most {MAX_LAYERS}")
    if not all(math.isfinite(d) and d >= 0 for d in depths):
        raise ConfigError(f"grid.depths_m must be finite depths >= 0 (metres, positive down), "
                          f"got {list(depths)}")
    if any(b <= a for a, b in zip(depths, depths[1:], strict=False)):
        raise ConfigError(f"grid.depths_m must increase strictly (shallowest first), got "
                          f"{list(depths)}")
    return depths


def optional_text(t: TableReader, key: str) -> str | None:
    """A string key that may be left out (None)."""
    if key not in t.table:
        return None
    value = t.text(key, "")
    if not value:
        raise ConfigError(f"{t.name(key)} must be a non-empty string (or left out)")
    return value


def read_displacement(value: Any) -> tuple[float, float]:
    """``truth.displace_m``: [east, north] in metres, finite, at most 100 km each."""
    if (not isinstance(value, list | tuple) or len(value) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            or not all(math.isfinite(v) and abs(v) <= 100_000 for v in value)):
        raise ConfigError(f"truth.displace_m must be [east, north] in metres (finite, at most "
                          f"100 km each), got {value!r}")
    return (float(value[0]), float(value[1]))


def read_metrics(table: Any) -> MetricsConfig:
    t = TableReader(table, "metrics", TABLE_KEYS["metrics"])
    threshold = t.table.get("excursion_threshold_c", "p90")
    if isinstance(threshold, str):
        text = threshold.strip()
        try:
            pct = float(text[1:]) if text[:1] == "p" else math.nan
        except ValueError:
            pct = math.nan
        if not 0 < pct < 100:
            raise ConfigError(f"metrics.excursion_threshold_c must be a temperature in C or "
                              f"\"pNN\" (the truth's NN-th percentile, 0 < NN < 100), got "
                              f"{threshold!r}")
        threshold = text
    else:
        threshold = t.number("excursion_threshold_c", 0.0)
    return MetricsConfig(
        hotspot_fraction=t.number("hotspot_fraction", 0.10, positive=True, maximum=1.0),
        front_fraction=t.number("front_fraction", 0.10, positive=True, maximum=1.0),
        excursion_threshold_c=threshold,
        excursion_side=t.text("excursion_side", "above", EXCURSION_SIDES),
    )


def read_vehicle(table: Any, index: int, grid: GridConfig) -> VehicleConfig:
    prefix = f"vehicles[{index}]"
    t = TableReader(table, prefix, VEHICLE_KEYS)
    if "name" not in t.table:
        raise ConfigError(f"{prefix}.name is missing")
    name = t.text("name", "")
    if (not name or any(c.isspace() for c in name) or not name.isascii()
            or any(c in name for c in ",:=/")):
        raise ConfigError(f"{prefix}.name must be a non-empty ASCII name without spaces or "
                          f"',', ':', '=', '/' (it names the vehicle over IMC), got {name!r}")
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
    lawnmower_depth = t.text("lawnmower_depth", "layer", LAWNMOWER_DEPTHS)
    if "lawnmower_depth" in t.table and preplanned != "lawnmower":
        raise ConfigError(f"{prefix}.lawnmower_depth applies to preplanned = \"lawnmower\" only")
    if lawnmower_depth == "yoyo" and len(grid.depths_m) < 2:
        raise ConfigError(f"{prefix}.lawnmower_depth = \"yoyo\" needs a grid of several depth "
                          f"layers ([grid] depths_m)")
    assert start is not None
    return VehicleConfig(
        name=name,
        start_cell=start,
        speed_m_s=t.number("speed_m_s", 1.6, positive=True, maximum=10.0),
        depth_m=t.number("depth_m", grid.depth_m, minimum=0.0),
        max_pitch_deg=t.number("max_pitch_deg", 15.0, positive=True, maximum=45.0),
        first_waypoint=first,
        planner_overrides=dict(overrides),
        start_time_s=t.number("start_time_s", 0.0, minimum=0.0),
        preplanned=preplanned,
        lawnmower_depth=lawnmower_depth,
    )


def read_sensor_faults(table: Any) -> SensorFaults:
    """``[sensor] faults``, checked."""
    t = TableReader(table, "sensor.faults", TABLE_KEYS["sensor.faults"])
    start = t.table.get("stuck_start_s")
    return SensorFaults(
        spike_rate=t.number("spike_rate", 0.0, minimum=0.0, maximum=1.0),
        spike_size_c=t.number("spike_size_c", 2.0, minimum=0.0),
        stuck_s=t.number("stuck_s", 0.0, minimum=0.0),
        stuck_start_s=None if start is None else t.number("stuck_start_s", 0.0, minimum=0.0),
        dropout_rate=t.number("dropout_rate", 0.0, minimum=0.0, maximum=1.0),
        drift_c_per_h=t.number("drift_c_per_h", 0.0),
    )


def read_fleet_key(table: TableReader, base_dir: Path | None) -> dict[str, str]:
    """``fleet_key`` and ``fleet_key_file`` (a path relative to the mission file), checked:
    the key itself, read from the file when one is named."""
    from auvsampler.imc.share_mac import fleet_key

    text, file = table.table.get("fleet_key"), table.table.get("fleet_key_file")
    for key, value in (("fleet_key", text), ("fleet_key_file", file)):
        if value is not None and not isinstance(value, str):
            raise ConfigError(f"{table.name(key)} must be a string, got {value!r}")
    if file is not None:
        p = Path(file).expanduser()
        file = str(p if p.is_absolute() or base_dir is None else base_dir / p)
    try:
        secret = fleet_key(text, file)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if secret is None:
        return {}
    return {"fleet_key": secret.decode("utf-8"),
            **({} if file is None else {"fleet_key_file": file})}
