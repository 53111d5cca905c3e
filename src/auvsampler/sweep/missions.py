"""Missions of a sweep's runs: a scenario placed, noised and set, then seeded and launched.

Unless told otherwise a sweep adds sensor noise of :data:`DEFAULT_NOISE_SD_C` to scenarios that
have none and launches each vehicle from a seeded sea cell within
:data:`DEFAULT_START_JITTER_CELLS` cells of its scenario launch cell (see
:mod:`auvsampler.sweep.plan`).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from auvsampler.mission import ConfigError, GridConfig, MissionConfig, load_scenario

DEFAULT_NOISE_SD_C = 0.005
DEFAULT_START_JITTER_CELLS = 2

Scalar = bool | int | float | str
Setting = tuple[str, Scalar]


def jitter_start_cells(mission: MissionConfig, seed: int, radius_cells: int,
                       land: np.ndarray | None = None) -> MissionConfig:
    """Move every vehicle's launch cell to a seeded cell within ``r`` cells in x and y.

    The new cell is drawn uniformly from the grid cells of the (2r+1) x (2r+1) square around
    the scenario's cell (only its sea cells when ``land``, an ``(nx, ny)`` mask, is given), by
    ``numpy.random.default_rng((seed, i))`` for vehicle ``i``: two scenarios that launch from
    the same cells get the same launch cells for the same seed. Without land in the square the
    draw is the same with and without the mask.
    """
    if radius_cells < 0:
        raise ConfigError(f"start jitter must be >= 0 cells, got {radius_cells}")
    if radius_cells == 0:
        return mission
    raw = copy.deepcopy(mission.raw)
    raw_vehicles = raw.get("vehicles") if isinstance(raw.get("vehicles"), list) else None
    vehicles = []
    for i, v in enumerate(mission.vehicles):
        ix0, iy0 = v.start_cell
        if land is not None and land[ix0, iy0]:
            raise ConfigError(f"vehicle {v.name!r} starts on land at cell {[ix0, iy0]}")
        xs = np.arange(max(0, ix0 - radius_cells), min(mission.grid.nx, ix0 + radius_cells + 1))
        ys = np.arange(max(0, iy0 - radius_cells), min(mission.grid.ny, iy0 + radius_cells + 1))
        cells = [(int(x), int(y)) for x in xs for y in ys if land is None or not land[x, y]]
        cell = cells[int(np.random.default_rng((seed, i)).integers(len(cells)))]
        vehicles.append(replace(v, start_cell=cell))
        if raw_vehicles is not None and i < len(raw_vehicles):
            raw_vehicles[i]["start_cell"] = list(cell)
    return replace(mission, vehicles=tuple(vehicles), raw=raw)


def grid_land(path: Path, g: GridConfig) -> np.ndarray:
    """The ``(nx, ny)`` land mask of a mission grid on a data file (True: land)."""
    from auvsampler.mission import mission_grid
    from oceanserver import open_field

    try:
        data = open_field(path)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read the data file {path}: {exc}") from None
    return mission_grid(data, g.nx, g.ny, g.cell_size_m, g.centre_latlon_deg, g.depth_m).land


def land_if_readable(mission: MissionConfig) -> np.ndarray | None:
    """The grid's land mask (land in the forecast or the truth), or None when a data file
    cannot be read here (the workers may still have it: their runs report the error if they
    do not)."""
    from auvsampler.mission import mission_land
    from oceanserver import FieldFormatError

    try:
        return mission_land(mission)
    except (ConfigError, FieldFormatError, OSError):
        return None


Prepare = Callable[[MissionConfig], MissionConfig]


def base_mission(
    source: str,
    settings: Sequence[Setting] = (),
    *,
    hours: float | None = None,
    data_file: str | None = None,
    noise_sd_c: float | None = None,
    prepare: Prepare | None = None,
) -> MissionConfig:
    """A run's mission before its seed: scenario, overrides, noise, settings, ``prepare``.

    ``noise_sd_c=None`` adds :data:`DEFAULT_NOISE_SD_C` only where the scenario has no sensor
    noise; a number sets it for every scenario (0 turns noise off). ``settings`` come after the
    noise, so varying ``sensor.noise_sd_c`` wins. ``prepare`` places the result in a mission
    area (data file, grid centre, launch cells) on its final grid.
    """
    mission = load_scenario(source).with_overrides(data_file=data_file, duration_h=hours)
    if noise_sd_c is None:
        if mission.sensor.noise_sd_c == 0:
            mission = mission.with_setting("sensor.noise_sd_c", DEFAULT_NOISE_SD_C)
    else:
        mission = mission.with_setting("sensor.noise_sd_c", float(noise_sd_c))
    for key, value in settings:
        mission = mission.with_setting(key, value)
    return mission if prepare is None else prepare(mission)


def seeded_mission(base: MissionConfig, seed: int,
                   start_jitter_cells: int = DEFAULT_START_JITTER_CELLS,
                   land: np.ndarray | None = None) -> MissionConfig:
    """Seed ``seed`` of a base mission: the seed set, the launch cells jittered."""
    return jitter_start_cells(base.with_overrides(seed=seed), seed, start_jitter_cells, land)


def build_mission(
    source: str,
    seed: int,
    settings: Sequence[Setting] = (),
    *,
    hours: float | None = None,
    data_file: str | None = None,
    noise_sd_c: float | None = None,
    start_jitter_cells: int = DEFAULT_START_JITTER_CELLS,
    prepare: Prepare | None = None,
    land: np.ndarray | None = None,
) -> MissionConfig:
    """The mission of one run (:func:`base_mission`, then :func:`seeded_mission`)."""
    base = base_mission(source, settings, hours=hours, data_file=data_file,
                        noise_sd_c=noise_sd_c, prepare=prepare)
    return seeded_mission(base, seed, start_jitter_cells, land)
