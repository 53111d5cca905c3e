"""netCDF decoding shared by the readers: opening, packing, fill values, units, time axes.

Every function raises :class:`oceanserver.field.FieldFormatError` with the file's path in the
message; readers re-raise it as their own subclass. netCDF4 and cftime (with the HDF5 and netCDF
C libraries, some 15 MB resident) are imported when a file is first opened, not with this module:
a process that only asks the ocean server (a vehicle's actor) never loads them.
"""

from __future__ import annotations

import math
import os
import pathlib
import threading
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from oceanserver.field import FieldFormatError
from oceanserver.gridded import Variable, fill_down

KELVIN_OFFSET = 273.15
KELVIN_UNITS = {"k", "kelvin", "degk", "deg_k", "degrees_k", "degree_k", "degree_kelvin",
                "degrees_kelvin"}
CELSIUS_UNITS = {"c", "degc", "deg_c", "deg c", "celsius", "degree_celsius", "degrees_celsius",
                 "degrees_c", "degree_c", "°c", "degree c", "degrees c"}
SPEED_UNITS = {"m/s": 1.0, "m s-1": 1.0, "m.s-1": 1.0, "meter/second": 1.0, "meters/second": 1.0,
               "m s**-1": 1.0, "meter second-1": 1.0, "meters second-1": 1.0, "metre second-1": 1.0,
               "m sec-1": 1.0, "cm/s": 0.01, "cm s-1": 0.01}
LENGTH_UNITS = {"m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0, "cm": 0.01}

# The HDF5 library under netCDF4 is not thread-safe: one file is read at a time.
_OPEN_LOCK = threading.Lock()
T = TypeVar("T")


def read_dataset(path: str | os.PathLike[str], reader: Callable[[Any, pathlib.Path], T],
                 what: str = "an ocean-model file") -> T:
    """Open ``path`` raw (no auto mask/scale), run ``reader(ds, path)``, close it.

    Missing files, non-netCDF files and read errors become a one-line FieldFormatError.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise FieldFormatError(f"{path}: no such file")
    import netCDF4

    with _OPEN_LOCK:
        try:
            ds = netCDF4.Dataset(str(path), "r")
        except Exception as exc:
            raise FieldFormatError(f"{path}: not a readable netCDF file ({exc})") from exc
        try:
            ds.set_auto_maskandscale(False)
            return reader(ds, path)
        except FieldFormatError:
            raise
        except Exception as exc:  # HDF5 errors on truncated data, odd attribute types, ...
            raise FieldFormatError(f"{path}: cannot be read as {what} ({exc})") from exc
        finally:
            ds.close()


def attr(obj: Any, name: str, default: Any = None) -> Any:
    """An attribute of a netCDF variable or dataset, or ``default``."""
    try:
        return obj.getncattr(name)
    except (AttributeError, KeyError):
        return default


def norm_units(units: Any) -> str:
    return str(units).strip().lower() if units is not None else ""


def fill_values(var: Any) -> list[float]:
    fills = []
    for name in ("_FillValue", "missing_value"):
        v = attr(var, name)
        if v is not None:
            fills.extend(np.atleast_1d(np.asarray(v, dtype=float)).tolist())
    return fills


def invalid_mask(raw: np.ndarray, fills: list[float]) -> np.ndarray:
    """True where a packed array holds a fill value, a non-finite or a netCDF default fill."""
    bad = np.zeros(raw.shape, bool)
    if raw.dtype.kind == "f":
        bad |= ~np.isfinite(raw)
        bad |= np.abs(raw) > 1e30  # netCDF default float fill
    for f in fills:
        bad |= raw == np.asarray(f).astype(raw.dtype)
    return bad


def read_raw(var: Any, name: str, path: pathlib.Path) -> np.ndarray:
    try:
        return np.asarray(var[...])
    except Exception as exc:  # netCDF/HDF5 read errors
        raise FieldFormatError(f"{path}: cannot read variable {name!r}: {exc}") from exc


def decoded(ds: Any, name: str, path: pathlib.Path) -> np.ndarray:
    """A float64 array of variable ``name`` unpacked, with fill values replaced by NaN."""
    var = ds.variables[name]
    raw = read_raw(var, name, path)
    bad = invalid_mask(raw, fill_values(var))
    out = raw.astype(float) * float(attr(var, "scale_factor", 1.0)) + float(
        attr(var, "add_offset", 0.0))
    out[bad] = np.nan
    return out


def read_time(ds: Any, name: str, path: pathlib.Path) -> np.ndarray:
    """POSIX seconds of a CF time variable ("<unit> since <date>", any cftime calendar)."""
    var = ds.variables[name]
    units = attr(var, "units")
    if not units or " since " not in str(units):
        raise FieldFormatError(
            f"{path}: {name} has units {units!r}, expected '<unit> since <date>'")
    calendar = str(attr(var, "calendar", "standard"))
    values = np.atleast_1d(decoded(ds, name, path))
    if values.size == 0:
        raise FieldFormatError(f"{path}: the time axis is empty")
    if not np.all(np.isfinite(values)):
        raise FieldFormatError(f"{path}: the time axis has missing values")
    import cftime

    try:
        dates = cftime.num2date(values, str(units), calendar)
        posix = cftime.date2num(dates, "seconds since 1970-01-01 00:00:00", calendar)
    except Exception as exc:
        raise FieldFormatError(f"{path}: cannot decode time units {units!r}: {exc}") from exc
    posix = np.asarray(posix, dtype=float)
    if np.any(np.diff(posix) <= 0):
        raise FieldFormatError(f"{path}: time steps are not strictly increasing")
    return posix


def _temperature_offset(raw: np.ndarray, invalid: np.ndarray, scale: float, offset: float,
                        units: Any, path: pathlib.Path) -> float:
    """The add_offset that gives degrees Celsius (Kelvin by units, or by value without units)."""
    nunits = norm_units(units)
    if nunits in KELVIN_UNITS:
        return offset - KELVIN_OFFSET
    if nunits in CELSIUS_UNITS:
        return offset
    if nunits:
        raise FieldFormatError(f"{path}: temperature units {units!r} not understood")
    good = raw[~invalid].astype(float) * scale + offset
    median = float(np.median(good)) if good.size else 0.0
    if median > 150.0:
        return offset - KELVIN_OFFSET
    if not -5.0 < median < 60.0:
        raise FieldFormatError(f"{path}: temperature has no units and values "
                               f"(median {median:.1f}) fit neither K nor degC")
    return offset


def decode_variable(var: Any, name: str, canon: str, path: pathlib.Path,
                    raw: np.ndarray | None = None) -> Variable:
    """A packed :class:`Variable` in canonical units (``raw`` overrides the file's array).

    ``temperature`` becomes degC, ``u_east``/``v_north`` m/s and ``elevation`` m; other
    variables keep their units. 4-D arrays (time, depth, y, x) are filled down below their
    deepest valid layer.
    """
    if raw is None:
        raw = read_raw(var, name, path)
    if raw.dtype.kind not in "iuf":
        raise FieldFormatError(f"{path}: variable {name!r} is not numeric ({raw.dtype})")
    invalid = invalid_mask(raw, fill_values(var))
    scale = float(attr(var, "scale_factor", 1.0))
    offset = float(attr(var, "add_offset", 0.0))
    if not (math.isfinite(scale) and math.isfinite(offset)) or scale == 0:
        raise FieldFormatError(f"{path}: {name} has scale_factor={scale}, add_offset={offset}")
    units = attr(var, "units")
    nunits = norm_units(units)
    if canon == "temperature":
        offset = _temperature_offset(raw, invalid, scale, offset, units, path)
        units_out = "degC"
    elif canon in ("u_east", "v_north"):
        factor = SPEED_UNITS.get(nunits)
        if factor is None:
            if nunits:
                raise FieldFormatError(f"{path}: {name} units {units!r} not understood")
            factor = 1.0
        scale, offset, units_out = scale * factor, offset * factor, "m/s"
    elif canon == "elevation":
        factor = LENGTH_UNITS.get(nunits, 1.0 if not nunits else None)
        if factor is None:
            raise FieldFormatError(f"{path}: elevation units {units!r} not understood")
        scale, offset, units_out = scale * factor, offset * factor, "m"
    else:
        units_out = str(units) if units is not None else ""
    valid_layers = None
    if raw.ndim == 4:
        valid_layers = np.sum(~invalid[0], axis=0)
        raw, invalid = fill_down(raw, invalid)
    return Variable(canon, name, np.ascontiguousarray(raw), np.ascontiguousarray(invalid),
                    scale, offset, units_out, valid_layers)


def bottom_from_layers(fields: dict[str, Variable], zc: np.ndarray) -> np.ndarray:
    """Bathymetry ``(ny, nx)`` when the file has none: the bottom of the deepest layer with data.

    A layer's bottom is taken half-way to the next centre (its centre for a single layer). Nodes
    without data in any layer are land (NaN); without any 3-D field every wet node is infinitely
    deep.
    """
    deep = [v.valid_layers for v in fields.values() if v.valid_layers is not None]
    if not deep:
        sea = ~np.any([v.invalid[0] for v in fields.values()], axis=0)
        return np.where(sea, np.inf, np.nan)
    bottoms = np.empty(zc.size)
    previous = 0.0
    for k, centre in enumerate(zc):
        previous = bottoms[k] = max(2.0 * centre - previous, centre)
    nvalid = np.max(deep, axis=0)
    return np.where(nvalid > 0, bottoms[np.maximum(nvalid, 1) - 1], np.nan)
