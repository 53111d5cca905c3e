"""Mission areas for sweeps that compare methods on many fields.

An area is anything with a ``name`` (a folder name) and a ``prepare(mission) -> mission`` that
places any scenario in it, the ``prepare`` hook of :func:`auvsampler.sweep.plan.build_plan`.
A :class:`FieldCase` is one: a data file, where the grid lies on it (``None``: the file's
default grid, centred in its domain, as ``auvsampler sim --data FILE`` lays it) and,
optionally, the launch cells of the fleet there (``None``: the scenario's own).
:class:`PreparedArea` wraps a ready ``prepare`` function.
"""

from __future__ import annotations

import copy
import functools
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from auvsampler.grid import Cell
from auvsampler.mission import ConfigError, GridConfig, MissionConfig, mission_from_dict

_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]")


class Area(Protocol):
    """A mission area: its name and how a scenario is placed in it."""

    @property
    def name(self) -> str: ...

    def prepare(self, mission: MissionConfig) -> MissionConfig: ...


@dataclass(frozen=True)
class PreparedArea:
    """An area given by its name and a function that places a scenario in it."""

    name: str
    prepare: Callable[[MissionConfig], MissionConfig]


@dataclass(frozen=True)
class FieldCase:
    """One mission area: name (a folder name), data file, grid centre, launch cells."""

    name: str
    data_file: Path
    centre_latlon_deg: tuple[float, float] | None = None
    start_cells: tuple[Cell, ...] | None = None

    def prepare(self, mission: MissionConfig) -> MissionConfig:
        """``mission`` in this area: its data file, grid centre and launch cells.

        Vehicle ``i`` launches from ``start_cells[i]``; a configured first waypoint moves with
        its vehicle's launch cell (kept inside the grid) and is dropped where that is land.
        """
        centre = "centre" if self.centre_latlon_deg is None else list(self.centre_latlon_deg)
        placed = mission.with_overrides(data_file=str(self.data_file)).with_setting(
            "grid.centre", centre)
        if self.start_cells is None:
            return placed
        if len(self.start_cells) < len(placed.vehicles):
            raise ConfigError(f"area {self.name} has {len(self.start_cells)} launch cell(s) for "
                              f"{len(placed.vehicles)} vehicles")
        land = _land(str(placed.data_path()), placed.grid)
        raw = copy.deepcopy(placed.raw)
        for i, (v, cell) in enumerate(zip(placed.vehicles, self.start_cells, strict=False)):
            entry = raw["vehicles"][i]
            entry["start_cell"] = list(cell)
            if v.first_waypoint is not None:
                dx, dy = cell[0] - v.start_cell[0], cell[1] - v.start_cell[1]
                wx = int(np.clip(v.first_waypoint[0] + dx, 0, placed.grid.nx - 1))
                wy = int(np.clip(v.first_waypoint[1] + dy, 0, placed.grid.ny - 1))
                if land[wx, wy]:
                    entry.pop("first_waypoint", None)
                else:
                    entry["first_waypoint"] = [wx, wy]
        return mission_from_dict(raw, source=placed.source, base_dir=placed.base_dir)


@functools.lru_cache(maxsize=64)
def _land(data_path: str, grid: GridConfig) -> np.ndarray:
    from auvsampler.sweep import grid_land

    return grid_land(Path(data_path), grid)


def area_name(text: str) -> str:
    """A folder-safe area name."""
    return _UNSAFE.sub("_", text) or "area"


def file_case(path: str | Path) -> FieldCase:
    """The area of a data file as ``auvsampler sim --data FILE`` uses it (``embedded``: the
    shipped field); launch cells stay the scenarios'."""
    from auvsampler import default_data_file

    if str(path) == "embedded":
        return FieldCase("embedded", default_data_file())
    p = Path(path).expanduser().resolve()
    if not p.is_file():
        raise ConfigError(f"no data file {path}")
    return FieldCase(area_name(p.stem), p)
