"""Pre-mission preparation: the mission grid on an ocean field, its prior and its truth.

The grid is laid in a local east/north frame (``auvsampler.grid.MissionGrid``), centred in the
data domain unless told otherwise. A cell is land when the field has no temperature at its centre
at the mission depth at the first time step (land, outside the model domain or below the bottom).
The prior is the mean of the time steps per cell ("model-mean", the thesis's choice) or one flat
value ("flat"); the truth is the field at the truth time (default: the last step), interpolated
in time and clamped to the time axis (flagged) outside it.

A grid of several depth layers (``depths_m``) has a land mask per layer (``layer_land``: the
cells without temperature at that layer's depth at the first step), and the steps, prior and
truth are volumes ``(n_layers, nx, ny)`` sampled at each layer's depth (a flat prior is one value
over the whole volume). A grid of one layer keeps ``(nx, ny)`` maps.
"""

from __future__ import annotations

import datetime as dt
import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.grid import Cell, MissionGrid
from auvsampler.mission.config import ConfigError
from oceanserver.field import OUTSIDE_DOMAIN, OceanField

PRIORS = ("model-mean", "flat")
MISSION_NC = "mission.nc"
MISSION_JSON = "mission.json"
FORMAT_VERSION = 1


def default_starts(grid: MissionGrid) -> dict[str, Cell]:
    """The thesis's starts: lauv-simulator-1 at (0, 0), lauv-simulator-2 at (0, ny - 1)."""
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


def _layers(depth_m: float | None, depths_m: Sequence[float] | None) -> tuple[float, ...]:
    if depths_m is None or len(depths_m) == 0:
        return (0.5 if depth_m is None else float(depth_m),)
    return tuple(float(d) for d in depths_m)


def _check_depths(field: OceanField, depths_m: tuple[float, ...]) -> None:
    """Several layers need the file's depth axis to reach the deepest of them."""
    if len(depths_m) < 2:
        return
    levels = np.asarray(field.layer_centres_m, float)
    if levels.size == 0:
        raise ConfigError(f"grid.depths_m {list(depths_m)}: {field.path} holds surface fields "
                          "only (no depth axis), so it has no layers below the surface")
    deep = [d for d in depths_m if d > levels[-1]]
    if deep:
        raise ConfigError(f"grid.depths_m: layer depth {deep[0]:g} m lies below the deepest "
                          f"level of {field.path} ({levels[-1]:g} m)")


def mission_grid(field: OceanField, nx: int = 50, ny: int = 50, cell_size_m: float = 200.0,
                 centre_latlon_deg: tuple[float, float] | None = None,
                 depth_m: float = 0.5, *, depths_m: Sequence[float] | None = None
                 ) -> MissionGrid:
    """The mission grid at ``depths_m`` (default: one layer at ``depth_m``) with its land mask
    per layer (cells without temperature at the layer's depth at the first step)."""
    if centre_latlon_deg is None:
        centre_latlon_deg = field.centre_latlon_deg()
    layers = _layers(depth_m, depths_m)
    grid = MissionGrid(float(centre_latlon_deg[0]), float(centre_latlon_deg[1]), int(nx),
                       int(ny), float(cell_size_m), depths_m=layers)
    first = field.time_posix_s[:1]
    land = np.stack([np.isnan(_temperature_at(field, grid, d, first)[0][0]) for d in layers])
    return grid.with_land(layer_land=land)


def temperature_steps_c(field: OceanField, grid: MissionGrid, depth_m: float = 0.5,
                        times_posix_s: np.ndarray | None = None) -> np.ndarray:
    """``(n_steps, nx, ny)`` temperature of every time step (or of ``times_posix_s``) at the
    cell centres; NaN on land."""
    times = field.time_posix_s if times_posix_s is None else times_posix_s
    steps, _ = _temperature_at(field, grid, depth_m, times)
    steps[:, grid.land] = np.nan
    return steps


def _volume_at(field: OceanField, grid: MissionGrid, times_posix_s: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """``(n_times, n_layers, nx, ny)`` temperatures at every layer's depth (NaN on each layer's
    land) and the per-time clamp flag."""
    per_layer = [_temperature_at(field, grid, d, times_posix_s) for d in grid.depths_m]
    temp = np.stack([t for t, _ in per_layer], axis=1)
    temp[:, grid.layer_land] = np.nan
    return temp, per_layer[0][1]


@dataclass
class MissionFields:
    """Everything a mission needs from the ocean model, on the mission grid.

    One layer: ``steps_c`` is ``(n_steps, nx, ny)``, ``prior_c`` and ``truth_c`` ``(nx, ny)``.
    Several layers: ``(n_steps, n_layers, nx, ny)`` and ``(n_layers, nx, ny)``, NaN on each
    layer's land (``grid.layer_land``).
    """

    grid: MissionGrid
    depth_m: float
    steps_c: np.ndarray              # (n_steps, nx, ny) or (n_steps, n_layers, nx, ny)
    step_times_posix_s: np.ndarray   # (n_steps,)
    prior_c: np.ndarray              # (nx, ny) or (n_layers, nx, ny)
    truth_c: np.ndarray              # (nx, ny) or (n_layers, nx, ny)
    truth_time_posix_s: float
    truth_time_clamped: bool
    prior_kind: str

    @property
    def depths_m(self) -> tuple[float, ...]:
        """The depth layers of the maps (the grid's), shallowest first."""
        return self.grid.depths_m

    @property
    def is_volume(self) -> bool:
        """Whether the maps are volumes of several layers."""
        return self.grid.n_layers > 1

    @property
    def map_land(self) -> np.ndarray:
        """The land mask shaped like ``prior_c`` and ``truth_c``: ``grid.land`` for one layer,
        ``grid.layer_land`` for several."""
        return self.grid.layer_land if self.is_volume else self.grid.land

    def prior_mae_c(self) -> float:
        """Mean absolute difference between prior and truth over the sea cells (of every
        layer)."""
        ocean = ~self.map_land
        return float(np.mean(np.abs(self.prior_c[ocean] - self.truth_c[ocean])))


def truth_land(truth_field: OceanField, grid: MissionGrid, t_truth: float) -> np.ndarray:
    """``(n_layers, nx, ny)``: cells where the truth file has no temperature at the truth time
    (land there, outside its domain or below its bottom). Raises :class:`ConfigError` when the
    grid lies wholly outside the truth file's domain."""
    lat, lon = grid.cell_centres_latlon()
    outside = np.ones(grid.shape, bool)
    land = np.zeros(grid.volume_shape, bool)
    for k, d in enumerate(grid.depths_m):
        res = truth_field.sample(["temperature"], lat, lon, d, t_truth)
        status = np.asarray(res.status, object).reshape(grid.shape)
        outside &= np.equal(status, OUTSIDE_DOMAIN)
        land[k] = np.isnan(np.asarray(res.values["temperature"], float).reshape(grid.shape))
    if outside.all():
        raise ConfigError(
            f"truth.file {truth_field.path}: no overlap: the mission grid at "
            f"{grid.centre_lat_deg:.4f} N {grid.centre_lon_deg:.4f} E lies outside its domain")
    return land


def _check_truth(truth_field: OceanField, layers: tuple[float, ...], t_truth: float) -> None:
    """A truth file must reach the grid's layers and hold the truth time."""
    levels = np.asarray(truth_field.layer_centres_m, float)
    if len(layers) > 1 and (levels.size == 0 or layers[-1] > levels[-1]):
        deepest = "surface fields only" if levels.size == 0 else f"levels to {levels[-1]:g} m"
        raise ConfigError(f"truth.file {truth_field.path}: another grid: it has {deepest}, the "
                          f"mission's layers go to {layers[-1]:g} m")
    times = np.asarray(truth_field.time_posix_s, float)
    if not times[0] <= t_truth <= times[-1]:
        raise ConfigError(f"truth.time {_iso(t_truth)} is outside the time axis of "
                          f"{truth_field.path} ({_iso(times[0])} to {_iso(times[-1])})")


def build_mission_fields(field: OceanField, nx: int = 50, ny: int = 50,
                         cell_size_m: float = 200.0,
                         centre_latlon_deg: tuple[float, float] | None = None,
                         depth_m: float | None = None, prior: str = "model-mean",
                         truth_time_posix_s: float | None = None, *,
                         depths_m: Sequence[float] | None = None,
                         truth_field: OceanField | None = None,
                         prior_until_posix_s: float | None = None) -> MissionFields:
    """Grid, time steps, prior and truth of a mission (see the module docstring).

    ``depths_m`` lists the layers (default: one at ``depth_m``, 0.5 m when neither is given);
    ``depth_m`` (default: the shallowest layer) must be one of them. A layer deeper than the
    file's deepest level or without any sea cell is a :class:`ConfigError`.

    ``field`` is the forecast: the grid is laid on it, and its steps (only those at or before
    ``prior_until_posix_s`` when given) make ``steps_c`` and the prior. ``truth_field`` (None:
    ``field``) is the water the vehicles sample: the truth is its field at the truth time
    (default: its last step; with a ``truth_field`` the time must lie on its time axis), and a
    cell where either file has no temperature is land.
    """
    if prior not in PRIORS:
        raise ValueError(f"prior {prior!r} unknown; choose one of {', '.join(PRIORS)}")
    layers = _layers(depth_m, depths_m)
    depth_m = layers[0] if depth_m is None else depth_m
    if not all(np.isfinite(d) and d >= 0 for d in (depth_m, *layers)):
        raise ValueError(f"depth_m={depth_m} must be a depth in metres, positive down")
    if depth_m not in layers:
        raise ConfigError(f"depth_m {depth_m:g} is not one of the layer depths {list(layers)}")
    _check_depths(field, layers)
    step_times = np.asarray(field.time_posix_s, float)
    if prior_until_posix_s is not None:
        step_times = step_times[step_times <= prior_until_posix_s]
        if step_times.size == 0:
            raise ConfigError(f"data.prior_until {_iso(prior_until_posix_s)} is before the first "
                              f"step of {field.path} ({_iso(field.time_posix_s[0])})")
    truth_src = field if truth_field is None else truth_field
    t_truth = float(truth_src.time_posix_s[-1]) if truth_time_posix_s is None else float(
        truth_time_posix_s)
    if truth_field is not None:
        _check_truth(truth_field, layers, t_truth)
    grid = mission_grid(field, nx, ny, cell_size_m, centre_latlon_deg, layers[0],
                        depths_m=layers)
    for k, d in enumerate(layers):
        if not grid.layer_ocean[k].any():
            raise ConfigError(
                f"no sea cell: the {nx} x {ny} grid of {cell_size_m} m cells at "
                f"{grid.centre_lat_deg:.4f} N {grid.centre_lon_deg:.4f} E has no temperature "
                f"at {d:g} m (land, outside the model domain or below the bottom)")
    if truth_field is not None:
        common = grid.layer_land | truth_land(truth_field, grid, t_truth)
        empty = [d for k, d in enumerate(layers) if common[k].all()]
        if empty:
            raise ConfigError(f"truth.file {truth_field.path}: no sea in common with "
                              f"{field.path} at {empty[0]:g} m on the mission grid")
        grid = grid.with_land(layer_land=common)
    if grid.n_layers == 1:
        steps = temperature_steps_c(field, grid, layers[0], step_times)
        truth, clamped = _temperature_at(truth_src, grid, layers[0], np.array([t_truth]))
    else:
        steps, _ = _volume_at(field, grid, step_times)
        truth, clamped = _volume_at(truth_src, grid, np.array([t_truth]))
    land = grid.layer_land if grid.n_layers > 1 else grid.land
    with warnings.catch_warnings():  # land cells: mean of no values is NaN, as wanted
        warnings.simplefilter("ignore", RuntimeWarning)
        mean_steps = np.nanmean(steps, axis=0) if steps.shape[0] > 1 else steps[0].copy()
    if prior == "model-mean":
        prior_c = mean_steps
    else:
        prior_c = np.full(land.shape, float(np.nanmean(steps[:, ~land])))
    prior_c[land] = np.nan
    truth_c = truth[0]
    truth_c[land] = np.nan
    # a sea cell that lost its value at another time (rare: masks that change in time) keeps
    # the prior there so the truth stays defined wherever the grid says sea
    gap = ~land & np.isnan(truth_c)
    truth_c[gap] = prior_c[gap]
    return MissionFields(grid, float(depth_m), steps, step_times.copy(), prior_c, truth_c,
                         t_truth, bool(clamped[0]), prior)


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
        maps: tuple[str, ...] = ("ix", "iy")
        if fields.is_volume:  # one layer keeps the 2-D file
            maps = ("layer", "ix", "iy")
            ds.createDimension("layer", grid.n_layers)
            v = ds.createVariable("layer_depth", "f8", ("layer",))
            v.units = "m"
            v.positive = "down"
            v[:] = np.asarray(grid.depths_m, float)
        for name, arr, dims, units in (
            ("temperature_steps", fields.steps_c, ("step", *maps), "degC"),
            ("prior", fields.prior_c, maps, "degC"),
            ("truth", fields.truth_c, maps, "degC"),
            ("lat", lat, ("ix", "iy"), "degrees_north"),
            ("lon", lon, ("ix", "iy"), "degrees_east"),
        ):
            var = ds.createVariable(name, "f8", dims, fill_value=np.nan)
            var.units = units
            var[:] = arr
        ds.createVariable("land", "i1", ("ix", "iy"))[:] = grid.land.astype(np.int8)
        if fields.is_volume:
            ds.createVariable("layer_land", "i1", maps)[:] = grid.layer_land.astype(np.int8)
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
            layer_land = (np.asarray(ds["layer_land"][:], bool) if "layer_land" in ds.variables
                          else None)
    except OSError as exc:
        raise ValueError(f"{out}: cannot read {MISSION_NC} ({exc})") from exc
    if layer_land is not None:
        if layer_land.shape != grid.volume_shape:
            raise ValueError(f"{out}: layer land masks of shape {layer_land.shape} but the grid "
                             f"is {grid.volume_shape} (layers, nx, ny)")
        grid = grid.with_land(grid.land, layer_land)
    want = grid.volume_shape if grid.n_layers > 1 else grid.shape
    if prior.shape != want:
        raise ValueError(f"{out}: arrays of shape {prior.shape} but the grid is {want}")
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
