"""Reader of CF z-level netCDF files (NorKyst-800m / ROMS z-level output, CMEMS, ...).

What is read, from the metadata (see ``oceanserver.cf_layout`` for how variables are found):

* temperature (degC; Kelvin by units, or by value when units are absent), salinity, currents and
  sea-surface elevation, unpacked with ``scale_factor``/``add_offset``; fill values
  (``_FillValue``/``missing_value``, NaN) mark land and cells below the bottom;
* the time axis in any CF "<unit> since <date>" with its calendar (cftime);
* the depth axis, metres positive down (``positive = "up"`` axes are negated; a decreasing axis
  is reversed); a file without a depth axis holds surface fields;
* the horizontal grid: a ``polar_stereographic`` grid_mapping with uniform projection
  coordinates locates points through the projection (checked against the file's 2-D lat/lon);
  otherwise a 2-D lat/lon table is inverted on its triangulation; 1-D lat/lon axes directly;
* bathymetry from ``sea_floor_depth_below_sea_level`` (ROMS ``h``) where present, else the
  depth half-way below the deepest level with data; a node is land where neither temperature
  nor salinity has a value at its surface at the first step.

Currents: ``eastward_/northward_sea_water_velocity`` are used as they are. Grid-relative currents
(``x_/y_sea_water_velocity``, or variables named ``u``/``v`` without a standard name, as in
NorKyst) are rotated to east/north at every node, u_east = u cos(a) - v sin(a), v_north =
u sin(a) + v cos(a), with ``a`` the angle of the grid's x axis counter-clockwise from east, from
the file's ``angle`` variable (ROMS, radians) when present, else from the node latitudes and
longitudes (zero on a regular lat/lon grid). Both are exposed as ``u_east``/``v_north``.
Interpolation and the no-value reasons are those of ``oceanserver.gridded``.
"""

from __future__ import annotations

import logging
import math
import os
import pathlib
from typing import Any

import numpy as np

from oceanserver.cf_layout import CFLayout, NotCF, find_layout
from oceanserver.field import FieldFormatError
from oceanserver.gridded import GriddedField, Variable
from oceanserver.locators import AxesGrid, PolarStereographic, TabulatedGrid
from oceanserver.ncdecode import (
    LENGTH_UNITS,
    attr,
    decode_variable,
    decoded,
    norm_units,
    read_dataset,
    read_raw,
    read_time,
)

log = logging.getLogger(__name__)

_GRID_FIT_TOL_CELLS = 0.05


class CFZLevelField(GriddedField):
    """A CF z-level file loaded into memory, sampled with :meth:`sample`."""

    @classmethod
    def open(cls, path: str | os.PathLike) -> CFZLevelField:
        """Read and decode a CF z-level file; raises FieldFormatError when it is not one."""
        return read_dataset(path, cls.from_dataset, "a CF z-level file")

    @classmethod
    def from_dataset(cls, ds: Any, path: pathlib.Path) -> CFZLevelField:
        """Decode an open dataset (opened raw, without auto mask and scale)."""
        try:
            layout = find_layout(ds)
        except NotCF as exc:
            raise FieldFormatError(f"{path}: not a CF z-level file: {exc}") from None
        times = read_time(ds, layout.time, path)
        zc, flip = _read_depths(ds, layout, path)
        lats, lons = decoded(ds, layout.lat, path), decoded(ds, layout.lon, path)
        if not (np.all(np.isfinite(lats)) and np.all(np.isfinite(lons))):
            raise FieldFormatError(f"{path}: {layout.lat}/{layout.lon} have missing values")
        ny, nx = len(ds.dimensions[layout.y_dim]), len(ds.dimensions[layout.x_dim])
        if layout.latlon_2d:
            lats, lons = _to_yx(lats, ds.variables[layout.lat].dimensions, layout), _to_yx(
                lons, ds.variables[layout.lon].dimensions, layout)
        locator = _make_locator(ds, layout, path, lats, lons, ny, nx)
        fields = _read_fields(ds, layout, path, times.size, flip)
        _rotate_currents(ds, layout, path, fields, locator, ny, nx)
        bathy = _read_bathymetry(ds, layout, path, fields, zc)
        out = cls(path, times, zc, bathy, locator, fields)
        out.global_attributes = {k: str(ds.getncattr(k)) for k in ds.ncattrs()}
        return out


def _to_yx(arr: np.ndarray, dims: tuple[str, ...], layout: CFLayout) -> np.ndarray:
    return arr.T if tuple(dims) == (layout.x_dim, layout.y_dim) else arr


def _read_depths(ds: Any, layout: CFLayout, path: pathlib.Path) -> tuple[np.ndarray, bool]:
    """Level depths (m, positive down, increasing) and whether the file's axis is reversed."""
    if layout.depth is None:
        return np.zeros(0), False
    var = ds.variables[layout.depth]
    z = np.atleast_1d(decoded(ds, layout.depth, path)).astype(float)
    factor = LENGTH_UNITS.get(norm_units(attr(var, "units")), 1.0)
    z = z * factor
    if str(attr(var, "positive", "")).strip().lower() == "up" or (z.size and np.all(z <= 0)
                                                                   and np.any(z < 0)):
        z = -z
    if not np.all(np.isfinite(z)):
        raise FieldFormatError(f"{path}: depth axis {layout.depth} has missing values")
    flip = z.size > 1 and z[-1] < z[0]
    if flip:
        z = z[::-1]
    if np.any(np.diff(z) <= 0):
        raise FieldFormatError(f"{path}: depth axis {layout.depth} is not strictly monotonic")
    return z, bool(flip)


def _read_fields(ds: Any, layout: CFLayout, path: pathlib.Path, nt: int,
                 flip: bool) -> dict[str, Variable]:
    order = [layout.time_dim] + ([layout.depth_dim] if layout.depth_dim else []) + [
        layout.y_dim, layout.x_dim]
    out: dict[str, Variable] = {}
    names = dict(layout.variables)
    if "u_east" in names and "v_north" in names:
        names.pop("u_grid", None)
        names.pop("v_grid", None)
    if ("u_grid" in names) != ("v_grid" in names):
        log.warning("%s: only one grid-relative current component; currents not read", path)
        names.pop("u_grid", None)
        names.pop("v_grid", None)
    for canon, name in names.items():
        var = ds.variables[name]
        dims = [d for d in order if d in var.dimensions]
        raw = np.transpose(read_raw(var, name, path), [var.dimensions.index(d) for d in dims])
        if raw.shape[0] != nt:
            raise FieldFormatError(f"{path}: {name} has {raw.shape[0]} time steps, time has {nt}")
        if flip and raw.ndim == 4:
            raw = raw[:, ::-1]
        unit_kind = {"u_grid": "u_east", "v_grid": "v_north"}.get(canon, canon)
        decoded_var = decode_variable(var, name, unit_kind, path, raw=np.ascontiguousarray(raw))
        decoded_var.name = canon
        out[canon] = decoded_var
    if "temperature" not in out and "salinity" not in out:
        raise FieldFormatError(f"{path}: no temperature or salinity on the grid")
    return out


def grid_angle_rad(lats: np.ndarray, lons: np.ndarray) -> np.ndarray:
    """Angle of the grid's x axis counter-clockwise from east at every ``(ny, nx)`` node."""
    if lats.shape[1] < 2:
        return np.zeros(lats.shape)
    dlat = np.gradient(lats, axis=1)
    dlon = (np.gradient(np.unwrap(lons, period=360.0, axis=1), axis=1))
    return np.arctan2(dlat, dlon * np.cos(np.radians(lats)))


def _rotate_currents(ds: Any, layout: CFLayout, path: pathlib.Path,
                     fields: dict[str, Variable], locator: Any, ny: int, nx: int) -> None:
    """Replace grid-relative ``u_grid``/``v_grid`` by east/north ``u_east``/``v_north``."""
    if "u_grid" not in fields:
        return
    u, v = fields.pop("u_grid"), fields.pop("v_grid")
    if u.raw.shape != v.raw.shape:
        raise FieldFormatError(f"{path}: {u.file_name} and {v.file_name} differ in shape")
    angle = None
    if "angle" in ds.variables:
        avar = ds.variables["angle"]
        if set(avar.dimensions) == {layout.y_dim, layout.x_dim}:
            angle = _to_yx(decoded(ds, "angle", path), avar.dimensions, layout)
            if norm_units(attr(avar, "units")) in ("degree", "degrees"):
                angle = np.radians(angle)
    if angle is None:
        jj, ii = np.mgrid[0:ny, 0:nx]
        lat, lon = locator.latlon(ii.ravel().astype(float), jj.ravel().astype(float))
        angle = grid_angle_rad(np.reshape(lat, (ny, nx)), np.reshape(lon, (ny, nx)))
    cos_a, sin_a = np.cos(angle).astype(np.float32), np.sin(angle).astype(np.float32)
    uu = (u.raw * np.float32(u.scale) + np.float32(u.offset)).astype(np.float32)
    vv = (v.raw * np.float32(v.scale) + np.float32(v.offset)).astype(np.float32)
    invalid = u.invalid | v.invalid
    east = uu * cos_a - vv * sin_a
    north = uu * sin_a + vv * cos_a
    layers = u.valid_layers if u.valid_layers is None or v.valid_layers is None else np.minimum(
        u.valid_layers, v.valid_layers)
    for canon, arr, src in (("u_east", east, u), ("v_north", north, v)):
        arr[invalid] = np.nan
        fields[canon] = Variable(canon, src.file_name, np.ascontiguousarray(arr), invalid, 1.0,
                                 0.0, "m/s", layers)


def _read_bathymetry(ds: Any, layout: CFLayout, path: pathlib.Path,
                     fields: dict[str, Variable], zc: np.ndarray) -> np.ndarray:
    tracers = [fields[k] for k in ("temperature", "salinity") if k in fields]
    sea = np.zeros(tracers[0].raw.shape[-2:], bool)
    for var in tracers:
        sea |= var.valid_layers > 0 if var.valid_layers is not None else ~var.invalid[0]
    if layout.bathymetry is not None:
        var = ds.variables[layout.bathymetry]
        h = _to_yx(decoded(ds, layout.bathymetry, path), var.dimensions, layout)
        h = h * LENGTH_UNITS.get(norm_units(attr(var, "units")), 1.0)
        if np.nanmedian(h) < 0:        # given as an elevation (negative below sea level)
            h = -h
        return np.where(sea & (h > 0), h, np.nan)
    if zc.size == 0:
        return np.where(sea, np.inf, np.nan)
    # half-way to the next level below the deepest level with data (half a gap below the last)
    gaps = np.diff(zc) if zc.size > 1 else np.array([math.inf])
    bottoms = zc + np.append(gaps, gaps[-1]) / 2.0
    nvalid = np.max([v.valid_layers if v.valid_layers is not None else (~v.invalid[0]) * 1
                     for v in tracers], axis=0)
    return np.where(sea & (nvalid > 0), bottoms[np.maximum(nvalid, 1) - 1], np.nan)


def _make_locator(ds: Any, layout: CFLayout, path: pathlib.Path, lats: np.ndarray,
                  lons: np.ndarray, ny: int, nx: int) -> Any:
    if not layout.latlon_2d:
        for label, axis in (("latitude", lats), ("longitude", lons)):
            steps = np.diff(np.unwrap(axis, period=360.0)) if label == "longitude" else np.diff(
                axis)
            if axis.size > 1 and not (np.all(steps > 0) or np.all(steps < 0)):
                raise FieldFormatError(f"{path}: the {label} axis is not strictly monotonic")
        return AxesGrid(lats, np.unwrap(lons, period=360.0))
    proj = _polar_stereographic(ds, layout)
    if proj is not None:
        off_x, off_y, err = proj.fit_offsets(lats, lons)
        if err <= _GRID_FIT_TOL_CELLS:
            proj.off_x, proj.off_y = off_x, off_y
            return proj
        log.warning("%s: grid mapping %s disagrees with %s/%s by %.2f cells; locating points "
                    "from the latitude/longitude table", path, layout.grid_mapping, layout.lat,
                    layout.lon, err)
    if nx < 2 or ny < 2:
        raise FieldFormatError(f"{path}: a {nx} x {ny} grid without a usable grid mapping")
    return TabulatedGrid(lats, lons)


def _uniform_step(values: np.ndarray) -> float | None:
    if values.size < 2:
        return None
    steps = np.diff(values)
    step = float(np.mean(steps))
    return step if step > 0 and np.all(np.abs(steps - step) <= 1e-6 * abs(step)) else None


def _polar_stereographic(ds: Any, layout: CFLayout) -> PolarStereographic | None:
    """The grid's north-polar stereographic projection, when its metadata define one."""
    if layout.grid_mapping is None:
        return None
    gm = ds.variables[layout.grid_mapping]
    if str(attr(gm, "grid_mapping_name", "")) != "polar_stereographic":
        return None
    try:
        lat0 = float(attr(gm, "latitude_of_projection_origin", math.nan))
        lon0 = float(attr(gm, "straight_vertical_longitude_from_pole",
                          attr(gm, "longitude_of_projection_origin", math.nan)))
        if attr(gm, "standard_parallel") is not None:
            lat_ts = float(np.ravel(np.asarray(attr(gm, "standard_parallel"), float))[0])
        else:
            k0 = float(attr(gm, "scale_factor_at_projection_origin", 1.0))
            lat_ts = math.degrees(math.asin(min(max(2.0 * k0 - 1.0, -1.0), 1.0)))
        radius = attr(gm, "earth_radius")
        if radius is None and float(attr(gm, "inverse_flattening", 0.0) or 0.0) == 0.0:
            radius = attr(gm, "semi_major_axis")
        radius = float(radius) if radius is not None else math.nan
    except (TypeError, ValueError):
        return None
    if abs(lat0 - 90.0) > 1e-6 or not (math.isfinite(lon0) and radius > 0):
        return None
    xs, ys = ds.variables.get(layout.x_dim), ds.variables.get(layout.y_dim)
    if xs is None or ys is None or xs.ndim != 1 or ys.ndim != 1:
        return None
    unit = {"km": 1000.0}.get(norm_units(attr(xs, "units")), 1.0)
    dx = _uniform_step(np.asarray(xs[:], float) * unit)
    dy = _uniform_step(np.asarray(ys[:], float) * unit)
    if dx is None or dy is None or abs(dx - dy) > 1e-6 * dx:
        return None
    return PolarStereographic(lon0, lat_ts, radius, dx, (0.0, 0.0))
