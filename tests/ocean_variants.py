"""The same ocean written several ways: SINMOD or CF z-level layout, Celsius or Kelvin, with an
offset, or with time steps that differ by a constant (tests and benchmarks of odd files).

The ocean is the embedded field's temperature (decoded to degrees C) with its grid, depths,
bathymetry and time axis; temperature is written unpacked as float32, the usual type of model
products, so a Kelvin file carries its own rounding (about 3e-5 K near 280 K).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import netCDF4
import numpy as np

from auvsampler import default_data_file

KELVIN = 273.15


@dataclass
class Ocean:
    """The embedded field's temperature and geometry, temperature in degrees C."""

    temperature_c: np.ndarray      # (time, z, y, x), NaN on land and below the bottom
    time_days: np.ndarray          # days since 2016-01-14 00:00:00
    zc_m: np.ndarray
    layer_m: np.ndarray
    xc_m: np.ndarray
    yc_m: np.ndarray
    lats: np.ndarray
    lons: np.ndarray
    depth_m: np.ndarray
    attrs: dict


def embedded_ocean() -> Ocean:
    with netCDF4.Dataset(default_data_file()) as ds:
        temp = np.ma.filled(ds["temperature"][:].astype(float), np.nan) - KELVIN
        return Ocean(temp, np.asarray(ds["time"][:], float), np.asarray(ds["zc"][:], float),
                     np.asarray(ds["LayerDepths"][:], float), np.asarray(ds["xc"][:], float),
                     np.asarray(ds["yc"][:], float), np.asarray(ds["gridLats"][:], float),
                     np.asarray(ds["gridLons"][:], float),
                     np.ma.filled(ds["depth"][:].astype(float), np.nan),
                     {k: ds.getncattr(k) for k in ds.ncattrs() if k != "_FillValue"})


def constant_step_ocean(step_c: float = 0.03) -> Ocean:
    """The embedded ocean's first step, each later step warmer by ``step_c`` everywhere: the
    model's time-step spread is the same in every cell."""
    ocean = embedded_ocean()
    first = ocean.temperature_c[0]
    n = ocean.temperature_c.shape[0]
    ocean.temperature_c = np.stack([first + k * step_c for k in range(n)])
    return ocean


def write_sinmod(ocean: Ocean, path: Path, units: str = "degC", offset_c: float = 0.0) -> Path:
    """``ocean`` in the SINMOD samples layout (temperature float32 in ``units``)."""
    nt, nz, ny, nx = ocean.temperature_c.shape
    with netCDF4.Dataset(path, "w", format="NETCDF4_CLASSIC") as ds:
        ds.setncatts(ocean.attrs)
        for name, size in (("xc", nx), ("yc", ny), ("zc", nz), ("time", None)):
            ds.createDimension(name, size)
        t = ds.createVariable("time", "f8", ("time",))
        t.units = "days since 2016-01-14 00:00:00"
        t[:] = ocean.time_days
        for name, values in (("xc", ocean.xc_m), ("yc", ocean.yc_m), ("zc", ocean.zc_m),
                             ("LayerDepths", ocean.layer_m)):
            v = ds.createVariable(name, "f4", (name if name != "LayerDepths" else "zc",))
            v.units = "m"
            v[:] = values
        ds["zc"].positive = "down"
        for name, values in (("gridLats", ocean.lats), ("gridLons", ocean.lons)):
            ds.createVariable(name, "f4", ("yc", "xc"))[:] = values
        d = ds.createVariable("depth", "f4", ("yc", "xc"), fill_value=np.float32(9.96921e36))
        d.units = "m"
        d[:] = np.ma.masked_invalid(ocean.depth_m)
        _temperature(ds, ("time", "zc", "yc", "xc"), ocean, units, offset_c)
    return path


def write_cf(ocean: Ocean, path: Path, units: str = "degC", offset_c: float = 0.0) -> Path:
    """``ocean`` as a CF z-level file on its polar-stereographic grid (projection coordinates
    ``X``/``Y``, 2-D lat/lon, bathymetry ``h``)."""
    nt, nz, ny, nx = ocean.temperature_c.shape
    res = float(ocean.attrs["horizontal_resolution"])
    with netCDF4.Dataset(path, "w", format="NETCDF4_CLASSIC") as ds:
        ds.Conventions = "CF-1.8"
        ds.institution = ocean.attrs.get("institution", "")
        for name, size in (("X", nx), ("Y", ny), ("depth", nz), ("time", nt)):
            ds.createDimension(name, size)
        t = ds.createVariable("time", "f8", ("time",))
        t.units, t.axis, t.standard_name = "days since 2016-01-14 00:00:00", "T", "time"
        t[:] = ocean.time_days
        for name, std in (("X", "projection_x_coordinate"), ("Y", "projection_y_coordinate")):
            v = ds.createVariable(name, "f8", (name,))
            v.units, v.axis, v.standard_name = "m", name, std
            v[:] = res * np.arange(nx if name == "X" else ny)
        z = ds.createVariable("depth", "f8", ("depth",))
        z.units, z.positive, z.axis, z.standard_name = "m", "down", "Z", "depth"
        z[:] = ocean.zc_m
        gm = ds.createVariable("projection_stere", "i4")
        gm.grid_mapping_name = "polar_stereographic"
        gm.straight_vertical_longitude_from_pole = float(
            ocean.attrs["straight_vertical_longitude_from_pole"])
        gm.latitude_of_projection_origin = 90.0
        gm.standard_parallel = float(ocean.attrs["standard_parallel"])
        gm.earth_radius = 6_370_000.0
        for name, std, values in (("lat", "latitude", ocean.lats),
                                  ("lon", "longitude", ocean.lons)):
            v = ds.createVariable(name, "f8", ("Y", "X"))
            v.standard_name = std
            v.units = "degree_north" if name == "lat" else "degree_east"
            v[:] = values
        h = ds.createVariable("h", "f8", ("Y", "X"), fill_value=-999.0)
        h.standard_name, h.units = "sea_floor_depth_below_sea_level", "m"
        h[:] = np.ma.masked_invalid(ocean.depth_m)
        var = _temperature(ds, ("time", "depth", "Y", "X"), ocean, units, offset_c)
        var.grid_mapping = "projection_stere"
        var.coordinates = "lon lat"
    return path


def _temperature(ds: netCDF4.Dataset, dims: tuple[str, ...], ocean: Ocean, units: str,
                 offset_c: float) -> netCDF4.Variable:
    values = ocean.temperature_c + offset_c + (KELVIN if units == "K" else 0.0)
    v = ds.createVariable("temperature", "f4", dims, fill_value=np.float32(-32768.0))
    v.units = units
    v.standard_name = "sea_water_temperature"
    v[:] = np.ma.masked_invalid(values.astype(np.float32))
    return v
