"""The tables of a mission file whose keys depend on one another, read into their dataclasses
(:mod:`auvsampler.mission.config_tables`): the grid (``depth_m`` one of ``depths_m``), a vehicle
(its cells inside the grid, a lawnmower's depth plan) and the fleet key (read from its file).

Every key is read by its field (:func:`auvsampler.settings.read_settings`); bad values raise
:class:`ConfigError` naming the key, e.g. ``communication.loss_probability must be <= 1, got
1.5``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from auvsampler.mission.config_tables import (
    CommunicationConfig,
    ConfigError,
    GridConfig,
    VehicleConfig,
)
from auvsampler.mission.keys import TABLES
from auvsampler.settings import check_value, read_settings, setting_fields


def read_grid(table: Any) -> GridConfig:
    """``[grid]``: ``depth_m`` defaults to the shallowest of ``depths_m`` and must be one."""
    depths_field = next(s for s in setting_fields(GridConfig) if s.name == "depths_m")
    raw_depths = table.get("depths_m") if isinstance(table, dict) else None
    depths = None if raw_depths is None else check_value(depths_field, raw_depths,
                                                         "grid.depths_m")
    grid: GridConfig = read_settings(GridConfig, table, "grid",
                                     defaults=None if depths is None else {"depth_m": depths[0]})
    if depths is not None and grid.depth_m not in depths:
        raise ConfigError(f"grid.depth_m {grid.depth_m:g} is not one of grid.depths_m "
                          f"{[float(d) for d in depths]} (give one of them, or leave it out: "
                          "the shallowest)")
    return grid


def read_vehicle(table: Any, index: int, grid: GridConfig) -> VehicleConfig:
    """One ``[[vehicles]]`` entry: its depth defaults to the grid's, its cells are in the grid."""
    prefix = f"vehicles[{index}]"
    vehicle: VehicleConfig = read_settings(VehicleConfig, table, prefix,
                                           defaults={"depth_m": grid.depth_m})
    for key, cell in (("start_cell", vehicle.start_cell),
                      ("first_waypoint", vehicle.first_waypoint)):
        if cell is not None and not (0 <= cell[0] < grid.nx and 0 <= cell[1] < grid.ny):
            raise ConfigError(
                f"{prefix}.{key} {list(cell)} is outside the {grid.nx} x {grid.ny} grid"
            )
    if "lawnmower_depth" in table and vehicle.preplanned != "lawnmower":
        raise ConfigError(f"{prefix}.lawnmower_depth applies to preplanned = \"lawnmower\" only")
    if vehicle.lawnmower_depth == "yoyo" and len(grid.depths_m) < 2:
        raise ConfigError(f"{prefix}.lawnmower_depth = \"yoyo\" needs a grid of several depth "
                          f"layers ([grid] depths_m)")
    return vehicle


def read_communication(table: Any, base_dir: Path | None) -> CommunicationConfig:
    """``[communication]``, its fleet key read from ``fleet_key_file`` (a path relative to the
    mission file) when one is named."""
    from auvsampler.imc import fleet_key

    comm: CommunicationConfig = read_settings(TABLES["communication"], table, "communication")
    file = comm.fleet_key_file
    if file is not None:
        p = Path(file).expanduser()
        file = str(p if p.is_absolute() or base_dir is None else base_dir / p)
    try:
        secret = fleet_key(comm.fleet_key, file)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if secret is None:
        return comm
    return replace(comm, fleet_key=secret.decode("utf-8"), fleet_key_file=file)
