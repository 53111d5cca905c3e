"""A development suite of mission areas on real ocean-model output, and missions on them.

The areas are 10 km squares (50 x 50 cells of 200 m) cut from the NorKyst-800m 3-D subset that
the opendrift 1.14.12 sdist on PyPI ships (401 x 251 nodes of 800 m off Mid-Norway, 12 z-levels,
2016-01-14 00-02 UTC; data MET Norway, CC BY 4.0), none overlapping the embedded field's area.
They were picked for variety by ``scripts/field_suite_table.py``, which prints the table below
from the data (``--scan`` ranks candidate windows). Statistics are of the surface (0.5 m) on the
mission grid: the sea fraction of the cells, the sd and range of the truth (last step) over the
sea cells, and the MAE of the prior (mean of the steps) against the truth.

Use::

    from auvsampler.field_suite import SUITE_AREAS, area_mission
    mission = area_mission(load_scenario("default"), SUITE_AREAS[0])

``area_mission`` fetches the NorKyst file into the cache on first use
(``~/.cache/auvsampler``, or ``$AUVSAMPLER_CACHE``); ``file_area`` makes an area of any data file
so the same missions run on a new file as is.
"""

from __future__ import annotations

import copy
import math
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from auvsampler.cache import cache_dir
from auvsampler.grid import Cell, MissionGrid
from auvsampler.mission import MissionConfig, build_mission_fields, mission_from_dict, mission_grid
from oceanserver import FieldFormatError, OceanField, open_field

OPENDRIFT_SDIST = "opendrift==1.14.12"
NORKYST_MEMBER = ("tests/test_data/14Jan2016_NorKyst_z_3d/"
                  "NorKyst-800m_ZDEPTHS_his_00_3Dsubset.nc")
NORKYST_FILE = Path(NORKYST_MEMBER).name


class SuiteDataError(RuntimeError):
    """The suite's data file cannot be fetched or read; the message says why."""


@dataclass(frozen=True)
class FieldArea:
    """A mission area: a 10 km square centred on ``centre_latlon_deg`` of a data file.

    ``data_file`` is None for the suite's areas (the NorKyst subset, fetched on demand).
    """

    name: str
    centre_latlon_deg: tuple[float, float]
    character: str
    sea_fraction: float
    sd_c: float
    range_c: float
    prior_mae_c: float
    data_file: str | None = None


def _area(name: str, centre: tuple[float, float], sea: float, sd: float, rng: float, mae: float,
          character: str) -> FieldArea:
    return FieldArea(name, centre, character, sea, sd, rng, mae)


# Chosen by `scripts/field_suite_table.py --scan`; the statistics are what that script prints
# (it checks them): name, centre, sea fraction, sd C, range C, prior MAE C, character.
SUITE_AREAS: tuple[FieldArea, ...] = (
    _area("front", (62.2471, 5.0433), 1.0, 0.957, 2.728, 0.0877,
          "the sharpest surface-temperature front of the domain, open sea"),
    _area("smooth", (61.8516, 2.9381), 1.0, 0.011, 0.053, 0.0060,
          "smooth open water far offshore, almost uniform"),
    _area("coast-front", (62.4307, 5.9606), 0.634, 1.230, 3.505, 0.1440,
          "coast with land inside the square and a strong front along it"),
    _area("coast-calm", (62.6957, 6.5083), 0.900, 0.049, 0.303, 0.0123,
          "coast with land inside the square, calm water"),
    _area("changing", (63.9882, 4.9150), 1.0, 1.098, 3.102, 0.2418,
          "a large front that moves between the time steps: the prior is far off"),
    _area("filaments", (61.7449, 2.6434), 1.0, 0.041, 0.323, 0.0114,
          "weak filaments offshore, sharp for their small range"),
    _area("high-variance", (63.8038, 5.1050), 1.0, 1.167, 3.050, 0.1022,
          "open sea with the largest temperature variance"),
    _area("moderate", (63.5307, 5.2526), 1.0, 0.180, 0.637, 0.0247,
          "open sea with the embedded field's sd and prior error"),
    _area("low-variance", (61.8598, 3.5985), 1.0, 0.059, 0.392, 0.0580,
          "low variance with some structure; the field changes between steps"),
    _area("coast-moderate", (63.3605, 8.1894), 0.608, 0.298, 1.442, 0.0316,
          "coast with land inside the square, moderate variance"),
)


def _pip_download(dest: Path) -> Path:
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:",
           OPENDRIFT_SDIST, "-d", str(dest)]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise SuiteDataError(f"cannot download the {OPENDRIFT_SDIST} sdist with pip: {exc}") \
            from exc
    tars = sorted(dest.glob("opendrift-*.tar.gz"))
    if res.returncode != 0 or not tars:
        lines = [ln for ln in (res.stderr or res.stdout or "").splitlines() if ln.strip()]
        why = lines[-1].strip() if lines else f"exit status {res.returncode}"
        raise SuiteDataError(f"cannot download the {OPENDRIFT_SDIST} sdist with pip "
                             f"(`{' '.join(cmd[1:])}`): {why}")
    return tars[0]


def _extract(tar_path: Path, target: Path) -> None:
    try:
        with tarfile.open(tar_path, "r:gz") as tar:
            member = next((m for m in tar.getmembers()
                           if m.isfile() and m.name.endswith("/" + NORKYST_MEMBER)), None)
            if member is None:
                raise SuiteDataError(f"{tar_path.name} has no {NORKYST_MEMBER}")
            src = tar.extractfile(member)
            assert src is not None
            partial = target.with_suffix(".part")
            with src, open(partial, "wb") as out:
                shutil.copyfileobj(src, out)
            partial.replace(target)
    except (OSError, tarfile.TarError) as exc:
        raise SuiteDataError(f"cannot extract {NORKYST_MEMBER} from {tar_path}: {exc}") from exc


def norkyst_subset_path(cache_dir_path: str | os.PathLike | None = None) -> Path:
    """The cached NorKyst-800m subset, fetched from the opendrift sdist on PyPI when absent.

    Raises :class:`SuiteDataError` when pip cannot download the sdist or the file does not
    open as an ocean field.
    """
    folder = cache_dir(cache_dir_path)
    target = folder / NORKYST_FILE
    if not target.is_file():
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SuiteDataError(f"cannot create the cache folder {folder}: {exc}") from exc
        with tempfile.TemporaryDirectory(prefix="auvsampler-sdist-") as tmp:
            _extract(_pip_download(Path(tmp)), target)
    try:
        open_field(target).close()
    except FieldFormatError as exc:
        raise SuiteDataError(f"the cached suite file does not open ({exc}); delete it to "
                             "fetch it again") from exc
    return target


def area_data_path(area: FieldArea, data_path: str | os.PathLike | None = None) -> Path:
    """The data file of an area: ``data_path``, else the area's own, else the NorKyst subset."""
    if data_path is not None:
        return Path(data_path)
    if area.data_file is not None:
        return Path(area.data_file)
    return norkyst_subset_path()


def open_sea(grid: MissionGrid) -> np.ndarray:
    """The sea cells of the grid's largest 8-connected body of water (bays cut off by land
    inside the square are left out: a vehicle launched there could not leave them)."""
    labels, n = ndimage.label(grid.ocean, structure=np.ones((3, 3), bool))
    if n == 0:
        return np.zeros(grid.shape, bool)
    sizes = np.bincount(labels.ravel())[1:]
    return labels == 1 + int(np.argmax(sizes))


def nearest_sea_cell(grid: MissionGrid, cell: Cell) -> Cell:
    """``cell`` when it is in the open sea (:func:`open_sea`), else the open-sea cell nearest
    to it (ties: lowest ix, then iy)."""
    ix, iy = int(cell[0]), int(cell[1])
    water = open_sea(grid)
    if grid.contains((ix, iy)) and water[ix, iy]:
        return ix, iy
    sea = np.argwhere(water)
    if sea.size == 0:
        raise ValueError("the grid has no sea cell")
    d2 = (sea[:, 0] - ix) ** 2 + (sea[:, 1] - iy) ** 2
    k = int(np.argmin(d2))
    return int(sea[k, 0]), int(sea[k, 1])


def area_mission(config: MissionConfig, area: FieldArea,
                 data_path: str | os.PathLike | None = None,
                 field: OceanField | None = None) -> MissionConfig:
    """``config`` moved onto ``area``: its data file, the grid centred on the area, and every
    vehicle's start cell (and first waypoint) moved to the nearest sea cell of the area's grid.

    ``data_path`` overrides the area's file; ``field`` (that file, already open) saves a read.
    Everything else (planner, GP, duration, seed, name) stays as in ``config``.
    """
    path = area_data_path(area, data_path).expanduser().resolve()
    lat, lon = area.centre_latlon_deg
    out = config.with_setting("data.file", str(path)).with_setting("grid.centre", [lat, lon])
    own = field is None
    fld = open_field(path) if field is None else field
    try:
        grid = mission_grid(fld, out.grid.nx, out.grid.ny, out.grid.cell_size_m,
                            (lat, lon), out.grid.depth_m)
    finally:
        if own:
            fld.close()
    if not grid.ocean.any():
        raise ValueError(f"area {area.name!r}: no sea cell in the grid at {lat:.4f} N "
                         f"{lon:.4f} E of {path}")
    return starts_at_sea(out, grid.land)


# -- the suite with forecast error ------------------------------------------------------------
FORECAST_PRIOR_UNTIL = "2016-01-14T01:00:00Z"
"""The forecast of the forecast-error variant: the NorKyst steps of 00 and 01 UTC."""
TRUTH_TIME = "2016-01-14T02:00:00Z"
"""Its truth: the 02 UTC step, which no forecast step contains, moved (:data:`DISPLACEMENTS_M`)."""

# Each area's water moved 1-3 km: distances 1.0, 1.5, ... 3.0 km twice over, bearings 137.5
# degrees apart (the golden angle, so no two areas share a direction); (east, north) in m.
DISPLACEMENTS_M: dict[str, tuple[float, float]] = {
    area.name: (round(d * math.sin(math.radians(b)), 1), round(d * math.cos(math.radians(b)), 1))
    for area, d, b in zip(
        SUITE_AREAS, [1000.0 + 500.0 * (i % 5) for i in range(len(SUITE_AREAS))],
        [(45.0 + 137.5 * i) % 360.0 for i in range(len(SUITE_AREAS))], strict=True)
}


def with_forecast_error(mission: MissionConfig, prior_until: str, truth_time: str,
                        displace_m: tuple[float, float]) -> MissionConfig:
    """``mission`` with a truth its forecast has not seen: the prior and every pre-mission
    choice from the steps up to ``prior_until``, the truth at ``truth_time`` with the water
    moved ``displace_m`` (east, north); start cells moved to the nearest sea cell of both."""
    from auvsampler.mission import mission_land

    out = (mission.with_setting("data.prior_until", prior_until)
           .with_setting("truth.time", truth_time)
           .with_setting("truth.displace_m", [float(displace_m[0]), float(displace_m[1])]))
    return starts_at_sea(out, mission_land(out))


def last_step_error(mission: MissionConfig, displace_m: tuple[float, float]) -> MissionConfig:
    """:func:`with_forecast_error` on the mission's own file: the forecast every step but the
    last, the truth the last step moved ``displace_m``."""
    from auvsampler.mission import iso_utc

    with open_field(mission.data_path()) as data:
        times = data.time_posix_s
    if times.size < 2:
        raise ValueError(f"{mission.data_path()} has one time step: a truth the forecast has "
                         "not seen needs a later step than the forecast's")
    return with_forecast_error(mission, iso_utc(times[-2]), iso_utc(times[-1]), displace_m)


def forecast_error_mission(config: MissionConfig, area: FieldArea,
                           data_path: str | os.PathLike | None = None,
                           field: OceanField | None = None,
                           displace_m: tuple[float, float] | None = None) -> MissionConfig:
    """``config`` on ``area`` (:func:`area_mission`) with a truth the forecast has not seen:
    the prior and every pre-mission choice from the steps up to :data:`FORECAST_PRIOR_UNTIL`,
    the truth the step at :data:`TRUTH_TIME` with the water moved by ``displace_m`` (default:
    the area's :data:`DISPLACEMENTS_M`). Start cells are moved to the nearest sea cell of
    both (land in either is land)."""
    moved = DISPLACEMENTS_M.get(area.name, (1414.2, 1414.2)) if displace_m is None \
        else displace_m
    return with_forecast_error(area_mission(config, area, data_path, field),
                               FORECAST_PRIOR_UNTIL, TRUTH_TIME, moved)


def starts_at_sea(mission: MissionConfig, land: np.ndarray) -> MissionConfig:
    """Every vehicle's start cell (and first waypoint) moved to the nearest open-sea cell of a
    grid with ``land``."""
    grid = MissionGrid(0.0, 0.0, mission.grid.nx, mission.grid.ny, mission.grid.cell_size_m,
                       land)
    raw = copy.deepcopy(mission.raw)
    for vraw in raw["vehicles"]:
        for key in ("start_cell", "first_waypoint"):
            if key in vraw:
                vraw[key] = list(nearest_sea_cell(grid, tuple(vraw[key])))
    return mission_from_dict(raw, source=mission.source, base_dir=mission.base_dir)


def measure_area(field: OceanField, centre_latlon_deg: tuple[float, float], nx: int = 50,
                 ny: int = 50, cell_size_m: float = 200.0, depth_m: float = 0.5
                 ) -> dict[str, float]:
    """Sea fraction, truth sd and range (C) and prior MAE (C) of a mission grid on ``field``."""
    fields = build_mission_fields(field, nx, ny, cell_size_m, centre_latlon_deg, depth_m)
    sea = fields.grid.ocean
    truth = fields.truth_c[sea]
    return {"sea_fraction": float(sea.mean()), "sd_c": float(np.std(truth)),
            "range_c": float(np.ptp(truth)), "prior_mae_c": fields.prior_mae_c()}


def file_area(path: str | os.PathLike, centre_latlon_deg: tuple[float, float] | None = None,
              name: str | None = None, character: str = "user data file") -> FieldArea:
    """An area on any data file: centred on ``centre_latlon_deg`` or the data domain's centre,
    with its statistics measured like the suite's."""
    p = Path(path).expanduser().resolve()
    with open_field(p) as field:
        centre = centre_latlon_deg or field.centre_latlon_deg()
        stats = measure_area(field, (float(centre[0]), float(centre[1])))
    return FieldArea(name or p.stem, (float(centre[0]), float(centre[1])), character,
                     data_file=str(p), **stats)
