"""Pre-mission preparation: the mission grid on an ocean field, its prior and its truth.

The grid is laid in a local east/north frame (``auvsampler.grid.MissionGrid``), centred in the
data domain unless told otherwise. A cell is land when the field has no temperature at its centre
at the mission depth at the first time step (land, outside the model domain or below the bottom).
The prior is the mean of the time steps per cell ("model-mean", the seed's choice) or one flat
value ("flat"); the truth is the field at the truth time (default: the last step), interpolated
in time and clamped to the time axis (flagged) outside it.
"""

from __future__ import annotations

import datetime as dt
import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.grid import Cell, MissionGrid
from oceanserver.field import OceanField

PRIORS = ("model-mean", "flat")
MISSION_NC = "mission.nc"
MISSION_JSON = "mission.json"
FORMAT_VERSION = 1


def default_starts(grid: MissionGrid) -> dict[str, Cell]:
    """The seed's starts: lauv-simulator-1 at (0, 0), lauv-simulator-2 at (0, ny - 1)."""
    return {"lauv-simulator-1": (0, 0), "lauv-simulator-2": (0, grid.ny - 1)}


def _iso(posix_s: float) -> str:
    t = dt.datetime.fromtimestamp(float(posix_s), dt.UTC)
    return t.isoformat().replace("+00:00", "Z")


def _posix(iso: str) -> float:
    t = dt.datetime.fromisoformat(iso)
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    return t.timestamp()


def _temperature_at(field: OceanField, grid: MissionGrid, depth_m: float,
                    times_posix_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(n_times, nx, ny)`` temperatures at the cell centres and the per-time clamp flag."""
    lat, lon = grid.cell_centres_latlon()
    times = np.asarray(times_posix_s, float).reshape(-1, 1, 1)
    res = field.sample(["temperature"], lat[None], lon[None], depth_m, times)
    shape = (times.shape[0], grid.nx, grid.ny)
    clamped = res.time_clamped.reshape(shape)[:, 0, 0]
    return res.values["temperature"].reshape(shape), clamped


def mission_grid(field: OceanField, nx: int = 50, ny: int = 50, cell_size_m: float = 200.0,
                 centre_latlon_deg: tuple[float, float] | None = None,
                 depth_m: float = 0.5) -> MissionGrid:
    """The mission grid, one layer at ``depth_m``, with its land mask (cells without
    temperature at the first step)."""
    if centre_latlon_deg is None:
        centre_latlon_deg = field.centre_latlon_deg()
    grid = MissionGrid(float(centre_latlon_deg[0]), float(centre_latlon_deg[1]), int(nx),
                       int(ny), float(cell_size_m), depths_m=(float(depth_m),))
    temp, _ = _temperature_at(field, grid, depth_m, field.time_posix_s[:1])
    return grid.with_land(np.isnan(temp[0]))


def temperature_steps_c(field: OceanField, grid: MissionGrid, depth_m: float = 0.5
                        ) -> np.ndarray:
    """``(n_steps, nx, ny)`` temperature of every time step at the cell centres; NaN on land."""
    steps, _ = _temperature_at(field, grid, depth_m, field.time_posix_s)
    steps[:, grid.land] = np.nan
    return steps


@dataclass
class MissionFields:
    """Everything a mission needs from the ocean model, on the mission grid."""

    grid: MissionGrid
    depth_m: float
    steps_c: np.ndarray              # (n_steps, nx, ny)
    step_times_posix_s: np.ndarray   # (n_steps,)
    prior_c: np.ndarray              # (nx, ny)
    truth_c: np.ndarray              # (nx, ny)
    truth_time_posix_s: float
    truth_time_clamped: bool
    prior_kind: str

    def prior_mae_c(self) -> float:
        """Mean absolute difference between prior and truth over the sea cells."""
        ocean = self.grid.ocean
        return float(np.mean(np.abs(self.prior_c[ocean] - self.truth_c[ocean])))


def build_mission_fields(field: OceanField, nx: int = 50, ny: int = 50,
                         cell_size_m: float = 200.0,
                         centre_latlon_deg: tuple[float, float] | None = None,
                         depth_m: float = 0.5, prior: str = "model-mean",
                         truth_time_posix_s: float | None = None) -> MissionFields:
    """Grid, time steps, prior and truth of a mission (see the module docstring)."""
    if prior not in PRIORS:
        raise ValueError(f"prior {prior!r} unknown; choose one of {', '.join(PRIORS)}")
    if not (np.isfinite(depth_m) and depth_m >= 0):
        raise ValueError(f"depth_m={depth_m} must be a depth in metres, positive down")
    grid = mission_grid(field, nx, ny, cell_size_m, centre_latlon_deg, depth_m)
    if not grid.ocean.any():
        raise ValueError(
            f"no sea cell: the {nx} x {ny} grid of {cell_size_m} m cells at "
            f"{grid.centre_lat_deg:.4f} N {grid.centre_lon_deg:.4f} E has no temperature at "
            f"{depth_m} m (land, outside the model domain or below the bottom)")
    steps = temperature_steps_c(field, grid, depth_m)
    ocean = grid.ocean
    with warnings.catch_warnings():  # land cells: mean of no values is NaN, as wanted
        warnings.simplefilter("ignore", RuntimeWarning)
        mean_steps = np.nanmean(steps, axis=0) if steps.shape[0] > 1 else steps[0].copy()
    if prior == "model-mean":
        prior_c = mean_steps
    else:
        prior_c = np.full(grid.shape, float(np.nanmean(steps[:, ocean])))
    prior_c[grid.land] = np.nan
    t_truth = float(field.time_posix_s[-1]) if truth_time_posix_s is None else float(
        truth_time_posix_s)
    truth, clamped = _temperature_at(field, grid, depth_m, np.array([t_truth]))
    truth_c = truth[0]
    truth_c[grid.land] = np.nan
    # a sea cell that lost its value at another time (rare: masks that change in time) keeps
    # the prior there so the truth stays defined wherever the grid says sea
    gap = ocean & np.isnan(truth_c)
    truth_c[gap] = prior_c[gap]
    return MissionFields(grid, float(depth_m), steps, np.asarray(field.time_posix_s, float).copy(),
                         prior_c, truth_c, t_truth, bool(clamped[0]), prior)


def _check_starts(grid: MissionGrid, starts: dict[str, Cell]) -> dict[str, Cell]:
    out = {}
    for name, cell in starts.items():
        c = (int(cell[0]), int(cell[1]))
        if not grid.contains(c):
            raise ValueError(f"start cell {list(c)} of {name!r} is outside the {grid.nx} x "
                             f"{grid.ny} grid")
        if grid.land[c]:
            raise ValueError(f"start cell {list(c)} of {name!r} is land")
        out[name] = c
    return out


def write_mission(fields: MissionFields, out_dir: str | Path,
                  starts: dict[str, Cell] | None = None, *,
                  data_file: str | Path | None = None, credit: str | None = None) -> None:
    """Write ``mission.nc`` (arrays) and ``mission.json`` (grid, times, starts, provenance)."""
    grid = fields.grid
    starts = _check_starts(grid, default_starts(grid) if starts is None else starts)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lat, lon = grid.cell_centres_latlon()
    import netCDF4  # here, not with the module: a vehicle's actor never writes mission files

    with netCDF4.Dataset(out / MISSION_NC, "w") as ds:
        ds.title = "auvsampler mission fields on the mission grid"
        ds.cell_convention = ("ix counts cells west from the east edge, iy north from the south "
                              "edge; (0, 0) is the south-east corner")
        if credit:
            ds.credit = credit
        ds.createDimension("step", fields.steps_c.shape[0])
        ds.createDimension("ix", grid.nx)
        ds.createDimension("iy", grid.ny)
        v = ds.createVariable("step_time", "f8", ("step",))
        v.units = "seconds since 1970-01-01 00:00:00"
        v.calendar = "standard"
        v[:] = fields.step_times_posix_s
        for name, arr, dims, units in (
            ("temperature_steps", fields.steps_c, ("step", "ix", "iy"), "degC"),
            ("prior", fields.prior_c, ("ix", "iy"), "degC"),
            ("truth", fields.truth_c, ("ix", "iy"), "degC"),
            ("lat", lat, ("ix", "iy"), "degrees_north"),
            ("lon", lon, ("ix", "iy"), "degrees_east"),
        ):
            var = ds.createVariable(name, "f8", dims, fill_value=np.nan)
            var.units = units
            var[:] = arr
        ds.createVariable("land", "i1", ("ix", "iy"))[:] = grid.land.astype(np.int8)
    meta: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "grid": grid.to_dict(),
        "depth_m": fields.depth_m,
        "step_times": [_iso(t) for t in fields.step_times_posix_s],
        "truth_time": _iso(fields.truth_time_posix_s),
        "truth_time_posix_s": fields.truth_time_posix_s,
        "truth_time_clamped": fields.truth_time_clamped,
        "prior_kind": fields.prior_kind,
        "prior_mae_c": fields.prior_mae_c(),
        "starts": {name: {"cell": list(c), "lat_deg": grid.cell_centre_latlon(c)[0],
                          "lon_deg": grid.cell_centre_latlon(c)[1]}
                   for name, c in starts.items()},
        "data_file": str(data_file) if data_file is not None else None,
        "credit": credit,
        "arrays": MISSION_NC,
    }
    (out / MISSION_JSON).write_text(json.dumps(meta, indent=2) + "\n")


def read_mission(out_dir: str | Path) -> tuple[MissionFields, dict]:
    """Read what :func:`write_mission` wrote; returns the fields and the JSON metadata."""
    out = Path(out_dir)
    try:
        meta = json.loads((out / MISSION_JSON).read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{out}: no {MISSION_JSON}; run 'auvsampler premission'") from None
    except ValueError as exc:
        raise ValueError(f"{out / MISSION_JSON}: not valid JSON ({exc})") from exc
    grid = MissionGrid.from_dict(meta["grid"], float(meta["depth_m"]))
    import netCDF4

    try:
        with netCDF4.Dataset(out / meta.get("arrays", MISSION_NC)) as ds:
            steps = np.asarray(ds["temperature_steps"][:].filled(np.nan), float)
            prior = np.asarray(ds["prior"][:].filled(np.nan), float)
            truth = np.asarray(ds["truth"][:].filled(np.nan), float)
            times = np.asarray(ds["step_time"][:], float)
    except OSError as exc:
        raise ValueError(f"{out}: cannot read {MISSION_NC} ({exc})") from exc
    if prior.shape != grid.shape:
        raise ValueError(f"{out}: arrays of shape {prior.shape} but the grid is {grid.shape}")
    fields = MissionFields(grid, float(meta["depth_m"]), steps, times, prior, truth,
                           float(meta["truth_time_posix_s"]), bool(meta["truth_time_clamped"]),
                           str(meta["prior_kind"]))
    return fields, meta


def parse_time_posix_s(text: str) -> float:
    """POSIX seconds of an ISO-8601 date-time (UTC when it has no offset)."""
    try:
        return _posix(text)
    except ValueError as exc:
        raise ValueError(f"time {text!r} is not an ISO-8601 date-time") from exc


def data_credit(field: OceanField) -> str | None:
    """Credit line of a data file from its netCDF attributes (institution, licence)."""
    attrs = field.global_attributes
    who = attrs.get("institution") or attrs.get("source")
    if not who:
        return None
    licence = attrs.get("license") or attrs.get("licence")
    return f"{who} (licence: {licence})" if licence else who
