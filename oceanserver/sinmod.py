"""Reader of SINMOD "samples" netCDF files: decoded fields interpolated at (lat, lon, depth, time).

Everything is read from the file's own metadata: packing (``scale_factor``/``add_offset``),
fill values (``_FillValue``/``missing_value``), units (temperature in Kelvin is converted to
degrees Celsius), variable names (``u_east``/``v_north`` or ``u-velocity``/``v-velocity``, both
exposed as ``u_east``/``v_north``), the time axis (any CF "<unit> since <date>" understood by
cftime) and the polar-stereographic grid attributes.

Interpolation rules (see ``SinmodField.sample``):

* horizontal: bilinear on the model grid in projected coordinates. A point is inside the domain
  when it lies within the outer cells (up to half a cell beyond the outermost nodes, where the
  edge node's value holds); further out it is ``"outside domain"``.
* land: a node is land when its bathymetry is missing. When the land nodes carry half or more
  of the bilinear weight the point is ``"land"``; otherwise the weights are renormalised over the
  wet nodes, so a fill value never enters a result.
* bottom: ``"below bottom"`` when the depth exceeds the bathymetry interpolated (over the wet
  nodes) at the point, or when the nodes whose own bottom is at least that deep carry less than
  half the weight. Between a node's deepest layer centre and its bottom the deepest value holds.
* vertical: linear between layer centres; above the first centre the first layer's value.
  A negative depth (above the surface) is a ``ValueError``, like non-finite coordinates.
* time: linear between steps; outside the axis the nearest step is used and flagged in
  ``FieldSample.time_clamped``.
* a variable with its own mask (currents are often masked next to the coast) follows the same
  renormalisation over the nodes where it has data; where it has none, the point is ``"land"``.

Whenever ``status`` is not ``None`` every value of that point is NaN.
"""

from __future__ import annotations

import bisect
import logging
import math
import os
import pathlib
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cftime
import netCDF4
import numpy as np

log = logging.getLogger(__name__)

DEFAULT_EARTH_RADIUS_M = 6_370_000.0
KELVIN_OFFSET = 273.15

#: Reasons a point has no value.
LAND = "land"
OUTSIDE_DOMAIN = "outside domain"
BELOW_BOTTOM = "below bottom"

# Canonical name -> names seen in files, first match wins.
_ALIASES: dict[str, tuple[str, ...]] = {
    "temperature": ("temperature",),
    "salinity": ("salinity",),
    "u_east": ("u_east", "u-velocity"),
    "v_north": ("v_north", "v-velocity"),
    "elevation": ("elevation",),
}
_COORDINATE_VARIABLES = {"time", "xc", "yc", "zc", "LayerDepths", "depth", "gridLats", "gridLons",
                         "DXxDYy", "grid_mapping"}
_KELVIN_UNITS = {"k", "kelvin", "degk", "deg_k", "degrees_k"}
_CELSIUS_UNITS = {"c", "degc", "deg_c", "deg c", "celsius", "degree_celsius", "degrees_celsius",
                  "degrees_c", "degree_c", "°c"}
_SPEED_UNITS = {"m/s": 1.0, "m s-1": 1.0, "m.s-1": 1.0, "meter/second": 1.0, "meters/second": 1.0,
                "m s**-1": 1.0, "cm/s": 0.01, "cm s-1": 0.01}
_LENGTH_UNITS = {"m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0, "cm": 0.01}
_MOSTLY = 0.5  # share of the bilinear weight that must be wet / have data
_GRID_FIT_TOL_CELLS = 0.05


_OPEN_LOCK = threading.Lock()


class SinmodFormatError(ValueError):
    """The file is missing, corrupt or not in the SINMOD samples layout."""


@dataclass
class FieldSample:
    """Values at a batch of points (flat arrays, one entry per broadcast point)."""

    values: dict[str, np.ndarray]
    status: np.ndarray
    time_clamped: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """Boolean mask of the points that have values."""
        return np.equal(self.status, None)


@dataclass
class _Variable:
    """One field variable: packed array (filled down below its deepest valid layer)."""

    name: str
    file_name: str
    raw: np.ndarray          # (nt, nz, ny, nx) or (nt, ny, nx), the file's dtype
    invalid: np.ndarray      # same shape, bool: fill / missing
    scale: float
    offset: float
    units: str
    valid_layers: np.ndarray | None = None   # (ny, nx) layers with data at the first step

    @property
    def has_depth(self) -> bool:
        return self.raw.ndim == 4


# ---------------------------------------------------------------------------------------------
# Horizontal grid location
# ---------------------------------------------------------------------------------------------
class _PolarStereographic:
    """Spherical north-polar stereographic grid: (lat, lon) <-> fractional node indices."""

    def __init__(self, lon0_deg: float, lat_ts_deg: float, radius_m: float, res_m: float,
                 pole_xy: tuple[float, float], node_offset: tuple[float, float] = (1.5, 1.5)):
        self.lon0 = math.radians(lon0_deg)
        self.scale_m = radius_m * (1.0 + math.sin(math.radians(lat_ts_deg)))
        self.res_m = res_m
        self.pole_x, self.pole_y = pole_xy
        # SINMOD counts grid units from 1 with cell centres at half units, so the 0-based node k
        # sits at grid coordinate k + 1.5; refined from gridLats/gridLons when they are present.
        self.off_x, self.off_y = node_offset

    def grid_units(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, ...]:
        phi = np.radians(lat_deg)
        dlam = np.radians(lon_deg) - self.lon0
        rho = self.scale_m * np.tan(np.pi / 4.0 - phi / 2.0)
        return (rho * np.sin(dlam) / self.res_m + self.pole_x,
                -rho * np.cos(dlam) / self.res_m + self.pole_y)

    def index(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        gx, gy = self.grid_units(lat_deg, lon_deg)
        return gx - self.off_x, gy - self.off_y

    def index_scalar(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """``index`` for one point, without numpy overhead."""
        dlam = math.radians(lon_deg) - self.lon0
        rho = self.scale_m * math.tan(math.pi / 4.0 - math.radians(lat_deg) / 2.0)
        return (rho * math.sin(dlam) / self.res_m + self.pole_x - self.off_x,
                -rho * math.cos(dlam) / self.res_m + self.pole_y - self.off_y)

    def latlon(self, fi: np.ndarray, fj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = (np.asarray(fi, float) + self.off_x - self.pole_x) * self.res_m
        y = (np.asarray(fj, float) + self.off_y - self.pole_y) * self.res_m
        rho = np.hypot(x, y)
        lat = np.degrees(np.pi / 2.0 - 2.0 * np.arctan(rho / self.scale_m))
        lon = np.degrees(self.lon0 + np.arctan2(x, -y))
        lon = (lon + 180.0) % 360.0 - 180.0
        return lat, lon


class _TabulatedGrid:
    """Grid located from gridLats/gridLons alone: piecewise-linear inversion on a triangulation."""

    def __init__(self, lats: np.ndarray, lons: np.ndarray):
        from scipy.interpolate import LinearNDInterpolator

        self.lat0 = float(np.mean(lats))
        self.lon0 = float(np.mean(lons))
        ny, nx = lats.shape
        jj, ii = np.mgrid[0:ny, 0:nx]
        pts = np.column_stack(self._plane(lats.ravel(), lons.ravel()))
        self._to_index = LinearNDInterpolator(pts, np.column_stack([ii.ravel(), jj.ravel()]))
        self._lats = lats
        self._lons = lons

    def _plane(self, lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dlon = (np.asarray(lon, float) - self.lon0 + 180.0) % 360.0 - 180.0
        return (np.radians(dlon) * math.cos(math.radians(self.lat0)),
                np.radians(np.asarray(lat, float) - self.lat0))

    def index(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = self._to_index(np.column_stack(self._plane(lat_deg, lon_deg)))
        return out[:, 0], out[:, 1]

    def latlon(self, fi: np.ndarray, fj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from scipy.ndimage import map_coordinates

        coords = np.vstack([np.ravel(fj), np.ravel(fi)])
        return (map_coordinates(self._lats.astype(float), coords, order=1, mode="nearest"),
                map_coordinates(self._lons.astype(float), coords, order=1, mode="nearest"))


# ---------------------------------------------------------------------------------------------
# File reading helpers
# ---------------------------------------------------------------------------------------------
def _attr(obj: Any, name: str, default: Any = None) -> Any:
    try:
        return obj.getncattr(name)
    except (AttributeError, KeyError):
        return default


def _fill_values(var: Any) -> list[float]:
    fills = []
    for name in ("_FillValue", "missing_value"):
        v = _attr(var, name)
        if v is not None:
            fills.extend(np.atleast_1d(np.asarray(v, dtype=float)).tolist())
    return fills


def _invalid_mask(raw: np.ndarray, fills: list[float]) -> np.ndarray:
    bad = np.zeros(raw.shape, bool)
    if raw.dtype.kind == "f":
        bad |= ~np.isfinite(raw)
        bad |= np.abs(raw) > 1e30  # netCDF default float fill
    for f in fills:
        bad |= raw == np.asarray(f).astype(raw.dtype)
    return bad


def _decoded_coordinate(ds: Any, name: str, path: pathlib.Path) -> np.ndarray:
    """A float64 coordinate array with fill values replaced by NaN."""
    var = ds.variables[name]
    try:
        raw = np.asarray(var[...])
    except Exception as exc:  # netCDF/HDF5 read errors
        raise SinmodFormatError(f"{path}: cannot read variable {name!r}: {exc}") from exc
    bad = _invalid_mask(raw, _fill_values(var))
    out = raw.astype(float) * float(_attr(var, "scale_factor", 1.0)) + float(
        _attr(var, "add_offset", 0.0))
    out[bad] = np.nan
    return out


def _norm_units(units: Any) -> str:
    return str(units).strip().lower() if units is not None else ""


def _fill_down(raw: np.ndarray, invalid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Copy each node's last valid layer into the invalid layers below it (axis 1 = depth)."""
    nz = raw.shape[1]
    k = np.arange(nz).reshape(1, nz, 1, 1)
    src = np.where(invalid, -1, k)
    np.maximum.accumulate(src, axis=1, out=src)
    have = src >= 0
    src = np.maximum(src, 0)
    return np.take_along_axis(raw, src, axis=1), ~have | np.take_along_axis(invalid, src, axis=1)


# ---------------------------------------------------------------------------------------------
# The field
# ---------------------------------------------------------------------------------------------
class SinmodField:
    """A SINMOD samples file loaded into memory, sampled with :meth:`sample`."""

    def __init__(self, path: pathlib.Path, time_posix_s: np.ndarray, zc_m: np.ndarray,
                 bathymetry_m: np.ndarray, locator: Any, variables: dict[str, _Variable]):
        self.path = path
        self.time_posix_s = time_posix_s
        self.layer_centres_m = zc_m
        self.bathymetry_m = bathymetry_m          # (ny, nx), NaN on land
        self._locator = locator
        self._vars = variables
        self.variables: tuple[str, ...] = tuple(variables)
        self.units: dict[str, str] = {k: v.units for k, v in variables.items()}
        self.ny, self.nx = bathymetry_m.shape
        self._sea = np.isfinite(bathymetry_m) & (bathymetry_m > 0)
        self._sea_flat = self._sea.ravel()
        self._bathy_flat = np.where(self._sea, bathymetry_m, 0.0).ravel()
        self.global_attributes: dict[str, str] = {}
        self._times = [float(t) for t in time_posix_s]
        self._zc = [float(z) for z in zc_m]
        self._closed = False

    # -- opening ---------------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | os.PathLike) -> SinmodField:
        """Read and decode a SINMOD samples file; raises SinmodFormatError when it is not one."""
        path = pathlib.Path(path)
        if not path.is_file():
            raise SinmodFormatError(f"{path}: no such file")
        # The HDF5 library under netCDF4 is not thread-safe: one file is read at a time.
        with _OPEN_LOCK:
            try:
                ds = netCDF4.Dataset(str(path), "r")
            except Exception as exc:
                raise SinmodFormatError(f"{path}: not a readable netCDF file ({exc})") from exc
            try:
                ds.set_auto_maskandscale(False)
                return cls._from_dataset(ds, path)
            except SinmodFormatError:
                raise
            except Exception as exc:  # HDF5 errors on truncated data, odd attribute types, ...
                raise SinmodFormatError(
                    f"{path}: cannot be read as a SINMOD file ({exc})"
                ) from exc
            finally:
                ds.close()

    @classmethod
    def _from_dataset(cls, ds: Any, path: pathlib.Path) -> SinmodField:
        dims = ds.dimensions
        for dim in ("xc", "yc", "time"):
            if dim not in dims:
                raise SinmodFormatError(f"{path}: no dimension {dim!r}; not a SINMOD samples file")
        nx, ny = len(dims["xc"]), len(dims["yc"])
        if nx < 1 or ny < 1:
            raise SinmodFormatError(f"{path}: empty horizontal grid ({nx} x {ny})")
        times = cls._read_time(ds, path)
        zc = cls._read_layers(ds, path)
        fields = cls._read_fields(ds, path, len(times), zc, ny, nx)
        bathy = cls._read_bathymetry(ds, path, fields, zc, ny, nx)
        locator = cls._make_locator(ds, path, ny, nx)
        out = cls(path, times, zc, bathy, locator, fields)
        out.global_attributes = {k: str(ds.getncattr(k)) for k in ds.ncattrs()}
        return out

    @staticmethod
    def _read_time(ds: Any, path: pathlib.Path) -> np.ndarray:
        if "time" not in ds.variables:
            raise SinmodFormatError(f"{path}: no variable 'time'")
        var = ds.variables["time"]
        units = _attr(var, "units")
        if not units or " since " not in str(units):
            raise SinmodFormatError(
                f"{path}: time has units {units!r}, expected '<unit> since <date>'")
        calendar = str(_attr(var, "calendar", "standard"))
        values = np.asarray(var[:], dtype=float)
        if values.size == 0:
            raise SinmodFormatError(f"{path}: the time axis is empty")
        if not np.all(np.isfinite(values)):
            raise SinmodFormatError(f"{path}: the time axis has missing values")
        try:
            dates = cftime.num2date(values, str(units), calendar)
            posix = cftime.date2num(dates, "seconds since 1970-01-01 00:00:00", calendar)
        except Exception as exc:
            raise SinmodFormatError(f"{path}: cannot decode time units {units!r}: {exc}") from exc
        posix = np.asarray(posix, dtype=float)
        if np.any(np.diff(posix) <= 0):
            raise SinmodFormatError(f"{path}: time steps are not strictly increasing")
        return posix

    @staticmethod
    def _read_layers(ds: Any, path: pathlib.Path) -> np.ndarray:
        if "zc" in ds.variables:
            zc = _decoded_coordinate(ds, "zc", path)
        elif "LayerDepths" in ds.variables:
            thick = _decoded_coordinate(ds, "LayerDepths", path)
            zc = np.cumsum(thick) - thick / 2.0
        else:
            return np.zeros(0)
        zc = np.atleast_1d(zc).astype(float)
        if zc.size and (not np.all(np.isfinite(zc)) or np.any(np.diff(zc) <= 0)):
            raise SinmodFormatError(f"{path}: layer centre depths are not strictly increasing")
        return zc

    @staticmethod
    def _read_fields(ds: Any, path: pathlib.Path, nt: int, zc: np.ndarray, ny: int,
                     nx: int) -> dict[str, _Variable]:
        rename = {}
        for canon, names in _ALIASES.items():
            for n in names:
                if n in ds.variables:
                    rename.setdefault(n, canon)
        out: dict[str, _Variable] = {}
        for name, var in ds.variables.items():
            if name in _COORDINATE_VARIABLES:
                continue
            vdims = tuple(var.dimensions)
            if vdims == ("time", "zc", "yc", "xc"):
                if zc.size != len(ds.dimensions["zc"]):
                    raise SinmodFormatError(
                        f"{path}: {name} has depth layers but no zc/LayerDepths")
            elif vdims != ("time", "yc", "xc"):
                continue
            canon = rename.get(name, name)
            if canon in out:
                continue
            out[canon] = SinmodField._read_variable(var, name, canon, path)
        if not out:
            raise SinmodFormatError(
                f"{path}: no field variable with dimensions (time, zc, yc, xc) or (time, yc, xc); "
                "not a SINMOD samples file")
        return out

    @staticmethod
    def _read_variable(var: Any, name: str, canon: str, path: pathlib.Path) -> _Variable:
        try:
            raw = np.asarray(var[...])
        except Exception as exc:
            raise SinmodFormatError(f"{path}: cannot read variable {name!r}: {exc}") from exc
        if raw.dtype.kind not in "iuf":
            raise SinmodFormatError(f"{path}: variable {name!r} is not numeric ({raw.dtype})")
        invalid = _invalid_mask(raw, _fill_values(var))
        scale = float(_attr(var, "scale_factor", 1.0))
        offset = float(_attr(var, "add_offset", 0.0))
        if not (math.isfinite(scale) and math.isfinite(offset)) or scale == 0:
            raise SinmodFormatError(f"{path}: {name} has scale_factor={scale}, add_offset={offset}")
        units = _attr(var, "units")
        nunits = _norm_units(units)
        if canon == "temperature":
            if nunits in _KELVIN_UNITS:
                offset -= KELVIN_OFFSET
            elif nunits in _CELSIUS_UNITS:
                pass
            elif not nunits:
                good = raw[~invalid].astype(float) * scale + offset
                median = float(np.median(good)) if good.size else 0.0
                if median > 150.0:
                    offset -= KELVIN_OFFSET
                elif not -5.0 < median < 60.0:
                    raise SinmodFormatError(f"{path}: temperature has no units and values "
                                            f"(median {median:.1f}) fit neither K nor degC")
            else:
                raise SinmodFormatError(f"{path}: temperature units {units!r} not understood")
            units_out = "degC"
        elif canon in ("u_east", "v_north"):
            factor = _SPEED_UNITS.get(nunits)
            if factor is None:
                if nunits:
                    raise SinmodFormatError(f"{path}: {name} units {units!r} not understood")
                factor = 1.0
            scale, offset, units_out = scale * factor, offset * factor, "m/s"
        elif canon == "elevation":
            factor = _LENGTH_UNITS.get(nunits, 1.0 if not nunits else None)
            if factor is None:
                raise SinmodFormatError(f"{path}: elevation units {units!r} not understood")
            scale, offset, units_out = scale * factor, offset * factor, "m"
        else:
            units_out = str(units) if units is not None else ""
        valid_layers = None
        if raw.ndim == 4:
            valid_layers = np.sum(~invalid[0], axis=0)
            raw, invalid = _fill_down(raw, invalid)
        return _Variable(canon, name, np.ascontiguousarray(raw), np.ascontiguousarray(invalid),
                         scale, offset, units_out, valid_layers)

    @staticmethod
    def _read_bathymetry(ds: Any, path: pathlib.Path, fields: dict[str, _Variable],
                         zc: np.ndarray, ny: int, nx: int) -> np.ndarray:
        if "depth" in ds.variables and tuple(ds.variables["depth"].dimensions) == ("yc", "xc"):
            bathy = _decoded_coordinate(ds, "depth", path)
            bathy[~(bathy > 0)] = np.nan
            return bathy
        # No bathymetry: the bottom of the deepest layer with data in any 3-D field.
        deep = [v for v in fields.values() if v.valid_layers is not None]
        if not deep:
            sea = ~np.any([v.invalid[0] for v in fields.values()], axis=0)
            return np.where(sea, np.inf, np.nan)
        bottoms = np.empty(zc.size)
        previous = 0.0
        for k, centre in enumerate(zc):
            previous = bottoms[k] = max(2.0 * centre - previous, centre)
        nvalid = np.max([v.valid_layers for v in deep], axis=0)
        return np.where(nvalid > 0, bottoms[np.maximum(nvalid, 1) - 1], np.nan)

    @staticmethod
    def _make_locator(ds: Any, path: pathlib.Path, ny: int, nx: int) -> Any:
        lats = lons = None
        if "gridLats" in ds.variables and "gridLons" in ds.variables:
            lats = _decoded_coordinate(ds, "gridLats", path)
            lons = _decoded_coordinate(ds, "gridLons", path)
            if lats.shape != (ny, nx) or lons.shape != (ny, nx):
                raise SinmodFormatError(f"{path}: gridLats/gridLons are not (yc, xc) arrays")
            if not (np.all(np.isfinite(lats)) and np.all(np.isfinite(lons))):
                raise SinmodFormatError(f"{path}: gridLats/gridLons have missing values")
        proj = SinmodField._projection_from_attributes(ds)
        if proj is not None and lats is not None:
            gx, gy = proj.grid_units(lats, lons)
            jj, ii = np.mgrid[0:ny, 0:nx]
            off_x, off_y = float(np.median(gx - ii)), float(np.median(gy - jj))
            err = max(np.max(np.abs(gx - ii - off_x)), np.max(np.abs(gy - jj - off_y)))
            if err <= _GRID_FIT_TOL_CELLS:
                if abs(off_x - 1.5) > _GRID_FIT_TOL_CELLS or abs(off_y - 1.5) > _GRID_FIT_TOL_CELLS:
                    log.info("%s: grid nodes sit at grid units %+.3f, %+.3f (SINMOD: 1.5)",
                             path, off_x, off_y)
                proj.off_x, proj.off_y = off_x, off_y
                return proj
            log.warning("%s: grid attributes disagree with gridLats/gridLons by %.2f cells; "
                        "locating points from gridLats/gridLons", path, err)
            proj = None
        if proj is not None:
            return proj
        if lats is None:
            raise SinmodFormatError(
                f"{path}: neither gridLats/gridLons nor polar-stereographic grid attributes")
        if nx < 2 or ny < 2:
            raise SinmodFormatError(f"{path}: a {nx} x {ny} grid without grid attributes")
        return _TabulatedGrid(lats, lons)

    @staticmethod
    def _projection_from_attributes(ds: Any) -> _PolarStereographic | None:
        names = ("straight_vertical_longitude_from_pole", "latitude_of_projection_origin",
                 "standard_parallel", "horizontal_resolution", "coordinate_north_pole")
        vals = {n: _attr(ds, n) for n in names}
        if any(v is None for v in vals.values()):
            return None
        try:
            pole = np.asarray(vals["coordinate_north_pole"], float).ravel()
            lon0 = float(vals["straight_vertical_longitude_from_pole"])
            lat0 = float(vals["latitude_of_projection_origin"])
            lat_ts = float(np.asarray(vals["standard_parallel"], float).ravel()[0])
            res = float(vals["horizontal_resolution"])
        except (TypeError, ValueError):
            return None
        if pole.size != 2 or abs(lat0 - 90.0) > 1e-6 or not res > 0:
            return None
        radius = DEFAULT_EARTH_RADIUS_M
        mapping = _attr(ds, "grid_mapping")
        if isinstance(mapping, str) and mapping in ds.variables:
            r = _attr(ds.variables[mapping], "earth_radius")
            if r is not None and float(r) > 0:
                radius = float(r)
        return _PolarStereographic(lon0, lat_ts, radius, res, (float(pole[0]), float(pole[1])))

    # -- public queries --------------------------------------------------------------------
    def centre_latlon_deg(self) -> tuple[float, float]:
        """Latitude and longitude of the centre of the data domain."""
        lat, lon = self._locator.latlon(np.array([(self.nx - 1) / 2.0]),
                                        np.array([(self.ny - 1) / 2.0]))
        return float(np.ravel(lat)[0]), float(np.ravel(lon)[0])

    def node_latlon_deg(self) -> tuple[np.ndarray, np.ndarray]:
        """``(ny, nx)`` latitude and longitude of the model nodes from the grid projection."""
        jj, ii = np.mgrid[0:self.ny, 0:self.nx]
        lat, lon = self._locator.latlon(ii.ravel().astype(float), jj.ravel().astype(float))
        return np.reshape(lat, (self.ny, self.nx)), np.reshape(lon, (self.ny, self.nx))

    def grid_index(self, lat_deg: Any, lon_deg: Any) -> tuple[np.ndarray, np.ndarray]:
        """Fractional 0-based node indices (along xc, along yc) of positions."""
        lat = np.asarray(lat_deg, float)
        lon = np.asarray(lon_deg, float)
        fi, fj = self._locator.index(lat.ravel(), lon.ravel())
        return np.reshape(fi, lat.shape), np.reshape(fj, lat.shape)

    def grid_position_latlon_deg(self, fi: Any, fj: Any) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude of fractional 0-based node indices (inverse of grid_index)."""
        fi_a = np.asarray(fi, float)
        fj_a = np.asarray(fj, float)
        fi_a, fj_a = np.broadcast_arrays(fi_a, fj_a)
        lat, lon = self._locator.latlon(fi_a.ravel(), fj_a.ravel())
        return np.reshape(lat, fi_a.shape), np.reshape(lon, fi_a.shape)

    def _check_variables(self, variables: Sequence[str]) -> list[str]:
        if isinstance(variables, str):
            variables = [variables]
        names = list(variables)
        unknown = [v for v in names if v not in self._vars]
        if unknown:
            raise KeyError(f"unknown variable(s) {', '.join(map(repr, unknown))}; "
                           f"known: {', '.join(self.variables)}")
        return names

    def sample(self, variables: Sequence[str], lat_deg: Any, lon_deg: Any, depth_m: Any,
               time_posix_s: Any) -> FieldSample:
        """Interpolate ``variables`` at points; inputs broadcast together, outputs are flat.

        Raises KeyError for unknown variables and ValueError for non-finite inputs, latitudes
        outside [-90, 90], longitudes outside [-360, 360] or negative depths.
        """
        if self._closed:
            raise ValueError(f"{self.path}: the field is closed")
        names = self._check_variables(variables)
        if (hasattr(self._locator, "index_scalar") and np.ndim(lat_deg) == 0
                and np.ndim(lon_deg) == 0 and np.ndim(depth_m) == 0 and np.ndim(time_posix_s) == 0):
            return self._sample_point(names, float(lat_deg), float(lon_deg), float(depth_m),
                                      float(time_posix_s))
        lat, lon, depth, tim = (np.ravel(a).astype(float, copy=False) for a in
                                np.broadcast_arrays(*(np.asarray(x, float) for x in
                                                      (lat_deg, lon_deg, depth_m, time_posix_s))))
        self._validate(lat, lon, depth, tim)
        n = lat.size
        status = np.full(n, None, dtype=object)
        values = {v: np.full(n, np.nan) for v in names}

        # time
        nt = self.time_posix_s.size
        clamped = (tim < self.time_posix_s[0]) | (tim > self.time_posix_s[-1])
        if nt > 1:
            ft = np.interp(tim, self.time_posix_s, np.arange(nt, dtype=float))
            t0 = np.minimum(np.floor(ft).astype(np.intp), nt - 2)
            at = ft - t0
        else:
            t0 = np.zeros(n, np.intp)
            at = np.zeros(n)

        # horizontal
        fi, fj = self._locator.index(lat, lon)
        inside = ((fi >= -0.5) & (fi <= self.nx - 0.5) & (fj >= -0.5) & (fj <= self.ny - 0.5))
        inside &= np.isfinite(fi) & np.isfinite(fj)
        status[~inside] = OUTSIDE_DOMAIN
        idx = np.flatnonzero(inside)
        if idx.size == 0:
            return FieldSample(values, status, clamped)
        i0, ax = self._cell(fi[idx], self.nx)
        j0, ay = self._cell(fj[idx], self.ny)
        i1 = np.minimum(i0 + 1, self.nx - 1)
        j1 = np.minimum(j0 + 1, self.ny - 1)
        nodes = np.stack([j0 * self.nx + i0, j0 * self.nx + i1, j1 * self.nx + i0,
                          j1 * self.nx + i1])                                   # (4, m)
        w = np.stack([(1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay])
        d = depth[idx]

        sea = self._sea_flat[nodes]
        w_sea = np.sum(w * sea, axis=0)
        is_land = w_sea < _MOSTLY
        bathy_n = self._bathy_flat[nodes]
        with np.errstate(invalid="ignore", divide="ignore"):
            bathy_pt = np.sum(w * sea * bathy_n, axis=0) / w_sea
        wet = sea & (bathy_n >= d)
        w_wet = w * wet
        below = ~is_land & ((d > bathy_pt) | (np.sum(w_wet, axis=0) < _MOSTLY))

        # vertical
        zc = self.layer_centres_m
        nz = zc.size
        if nz > 1:
            k0 = np.clip(np.searchsorted(zc, d, side="right") - 1, 0, nz - 2)
            az = np.clip((d - zc[k0]) / (zc[k0 + 1] - zc[k0]), 0.0, 1.0)
        else:
            k0 = np.zeros(d.size, np.intp)
            az = np.zeros(d.size)
        k1 = np.minimum(k0 + 1, max(nz - 1, 0))

        no_data = np.zeros(idx.size, bool)
        ts, tw = t0[idx], at[idx]
        for name in names:
            var = self._vars[name]
            val, ok = self._node_values(var, nodes, ts, tw, k0, k1, az)
            wv = (w_wet if var.has_depth else w * sea) * ok
            wsum = np.sum(wv, axis=0)
            with np.errstate(invalid="ignore", divide="ignore"):
                res = np.sum(wv * np.where(ok, val, 0.0), axis=0) / wsum
            missing = wsum < _MOSTLY
            res[missing] = np.nan
            no_data |= missing
            values[name][idx] = res

        st = np.full(idx.size, None, dtype=object)
        st[no_data] = LAND
        st[below] = BELOW_BOTTOM
        st[is_land] = LAND
        status[idx] = st
        bad = np.flatnonzero(~np.equal(status, None))
        for name in names:
            values[name][bad] = np.nan
        return FieldSample(values, status, clamped)

    def _sample_point(self, names: list[str], lat: float, lon: float, d: float,
                      t: float) -> FieldSample:
        """``sample`` of a single point in plain Python (same rules, ~20x less overhead)."""
        if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(d)
                and math.isfinite(t) and abs(lat) <= 90.0 and abs(lon) <= 360.0 and d >= 0.0):
            self._validate(*(np.array([v]) for v in (lat, lon, d, t)))  # raises with a message
        times = self._times
        nt = len(times)
        clamped = t < times[0] or t > times[-1]
        if nt == 1 or t <= times[0]:
            t0, at = 0, 0.0
        elif t >= times[-1]:
            t0, at = nt - 2, 1.0
        else:
            t0 = min(bisect.bisect_right(times, t) - 1, nt - 2)
            at = (t - times[t0]) / (times[t0 + 1] - times[t0])

        def done(status: str | None, vals: dict[str, float]) -> FieldSample:
            st = np.empty(1, dtype=object)
            st[0] = status
            return FieldSample({n: np.array([vals.get(n, math.nan)]) for n in names}, st,
                               np.array([clamped]))

        fi, fj = self._locator.index_scalar(lat, lon)
        nx, ny = self.nx, self.ny
        if not (-0.5 <= fi <= nx - 0.5 and -0.5 <= fj <= ny - 0.5):
            return done(OUTSIDE_DOMAIN, {})
        i0, ax = self._cell_scalar(fi, nx)
        j0, ay = self._cell_scalar(fj, ny)
        i1, j1 = min(i0 + 1, nx - 1), min(j0 + 1, ny - 1)
        nodes = (j0 * nx + i0, j0 * nx + i1, j1 * nx + i0, j1 * nx + i1)
        w = ((1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay)
        sea = [bool(self._sea_flat.item(nd)) for nd in nodes]
        bathy = [self._bathy_flat.item(nd) for nd in nodes]
        w_sea = sum(wk for wk, sk in zip(w, sea, strict=True) if sk)
        if w_sea < _MOSTLY:
            return done(LAND, {})
        bathy_pt = sum(wk * bk for wk, sk, bk in zip(w, sea, bathy, strict=True) if sk) / w_sea
        wet = [sk and bk >= d for sk, bk in zip(sea, bathy, strict=True)]
        if d > bathy_pt or sum(wk for wk, ok in zip(w, wet, strict=True) if ok) < _MOSTLY:
            return done(BELOW_BOTTOM, {})
        zc = self._zc
        nz = len(zc)
        if nz > 1:
            k0 = min(max(bisect.bisect_right(zc, d) - 1, 0), nz - 2)
            az = min(max((d - zc[k0]) / (zc[k0 + 1] - zc[k0]), 0.0), 1.0)
        else:
            k0, az = 0, 0.0
        k1 = min(k0 + 1, max(nz - 1, 0))
        nxy = nx * ny
        vals: dict[str, float] = {}
        for name in names:
            var = self._vars[name]
            raw = var.raw.reshape(-1)
            inv = var.invalid.reshape(-1)
            t1 = min(t0 + 1, var.raw.shape[0] - 1)
            if var.has_depth:
                vz = var.raw.shape[1]
                corners = [((tt * vz + kk) * nxy, wt * wz) for tt, wt in ((t0, 1.0 - at), (t1, at))
                           for kk, wz in ((k0, 1.0 - az), (k1, az))]
                use = wet
            else:
                corners = [(t0 * nxy, 1.0 - at), (t1 * nxy, at)]
                use = sea
            num = wsum = 0.0
            for nd, wk, uk in zip(nodes, w, use, strict=True):
                if not uk or wk == 0.0:
                    continue
                val = 0.0
                ok = True
                for base, wc in corners:
                    val += raw.item(base + nd) * wc
                    if wc != 0.0 and inv.item(base + nd):
                        ok = False
                if ok:
                    num += wk * (val * var.scale + var.offset)
                    wsum += wk
            if wsum < _MOSTLY:
                return done(LAND, {})
            vals[name] = num / wsum
        return done(None, vals)

    @staticmethod
    def _cell_scalar(f: float, n: int) -> tuple[int, float]:
        if n == 1:
            return 0, 0.0
        fc = min(max(f, 0.0), n - 1.0)
        i0 = min(int(math.floor(fc)), n - 2)
        return i0, fc - i0

    @staticmethod
    def _validate(lat: np.ndarray, lon: np.ndarray, depth: np.ndarray, tim: np.ndarray) -> None:
        for label, arr in (("latitude", lat), ("longitude", lon), ("depth", depth),
                           ("time", tim)):
            bad = ~np.isfinite(arr)
            if bad.any():
                k = int(np.argmax(bad))
                raise ValueError(f"{label} of point {k} is not a finite number ({arr[k]})")
        bad = np.abs(lat) > 90.0
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"latitude of point {k} is {lat[k]}, outside [-90, 90]")
        bad = np.abs(lon) > 360.0
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"longitude of point {k} is {lon[k]}, outside [-360, 360]")
        bad = depth < 0.0
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"depth of point {k} is {depth[k]} m: depths are positive down")

    @staticmethod
    def _cell(f: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Lower node index and fraction of fractional indices clamped to the node range."""
        if n == 1:
            return np.zeros(f.size, np.intp), np.zeros(f.size)
        fc = np.clip(f, 0.0, n - 1.0)
        i0 = np.minimum(np.floor(fc).astype(np.intp), n - 2)
        return i0, fc - i0

    def _node_values(self, var: _Variable, nodes: np.ndarray, t0: np.ndarray, at: np.ndarray,
                     k0: np.ndarray, k1: np.ndarray, az: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Values (4, m) at the stencil nodes interpolated in depth and time, and validity."""
        nt = var.raw.shape[0]
        t1 = np.minimum(t0 + 1, nt - 1)
        raw = var.raw.reshape(-1)
        inv = var.invalid.reshape(-1)
        nxy = self.nx * self.ny
        if var.has_depth:
            nz = var.raw.shape[1]
            corners = []
            for tt, wt in ((t0, 1.0 - at), (t1, at)):
                for kk, wk in ((k0, 1.0 - az), (k1, az)):
                    corners.append((((tt * nz + kk) * nxy)[None, :] + nodes, wt * wk))
        else:
            corners = [((t0 * nxy)[None, :] + nodes, 1.0 - at), ((t1 * nxy)[None, :] + nodes, at)]
        val = np.zeros(nodes.shape)
        ok = np.ones(nodes.shape, bool)
        for flat, weight in corners:
            val += raw[flat] * weight
            # a corner with zero weight does not spoil the value
            ok &= ~inv[flat] | (weight == 0.0)
        return val * var.scale + var.offset, ok

    # -- lifetime --------------------------------------------------------------------------
    def close(self) -> None:
        """Release the arrays (the file itself is closed once it has been read)."""
        self._closed = True
        self._vars = {}

    def __enter__(self) -> SinmodField:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"SinmodField({str(self.path)!r}, {self.nx}x{self.ny} nodes, "
                f"{self.layer_centres_m.size} layers, {self.time_posix_s.size} steps, "
                f"variables={self.variables})")
