"""Reader of SINMOD "samples" netCDF files: decoded fields interpolated at (lat, lon, depth, time).

Everything is read from the file's own metadata: packing (``scale_factor``/``add_offset``),
fill values (``_FillValue``/``missing_value``), units (temperature in Kelvin is converted to
degrees Celsius), variable names (``u_east``/``v_north`` or ``u-velocity``/``v-velocity``, both
exposed as ``u_east``/``v_north``), the time axis (any CF "<unit> since <date>" understood by
cftime) and the polar-stereographic grid attributes. Interpolation: ``oceanserver.gridded``.
"""

from __future__ import annotations

import logging
import os
import pathlib
from typing import Any

import numpy as np

from oceanserver.field import (
    BELOW_BOTTOM,
    LAND,
    OUTSIDE_DOMAIN,
    FieldFormatError,
    FieldSample,
)
from oceanserver.gridded import GriddedField, Variable
from oceanserver.locators import PolarStereographic, TabulatedGrid
from oceanserver.ncdecode import (
    attr,
    bottom_from_layers,
    decode_variable,
    decoded,
    read_dataset,
    read_time,
)

__all__ = ["BELOW_BOTTOM", "LAND", "OUTSIDE_DOMAIN", "FieldSample", "SinmodField",
           "SinmodFormatError", "is_sinmod"]

log = logging.getLogger(__name__)

DEFAULT_EARTH_RADIUS_M = 6_370_000.0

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
_GRID_FIT_TOL_CELLS = 0.05


class SinmodFormatError(FieldFormatError):
    """The file is missing, corrupt or not in the SINMOD samples layout."""


def is_sinmod(ds: Any) -> bool:
    """Whether an open dataset looks like a SINMOD samples file (xc/yc grid and coordinates)."""
    names = set(ds.variables)
    return ({"xc", "yc"} <= set(ds.dimensions)
            and bool(names & {"gridLats", "gridLons", "zc", "LayerDepths"}))


class SinmodField(GriddedField):
    """A SINMOD samples file loaded into memory, sampled with :meth:`sample`."""

    @classmethod
    def open(cls, path: str | os.PathLike) -> SinmodField:
        """Read and decode a SINMOD samples file; raises SinmodFormatError when it is not one."""
        try:
            return read_dataset(path, cls.from_dataset, "a SINMOD file")
        except SinmodFormatError:
            raise
        except FieldFormatError as exc:
            raise SinmodFormatError(str(exc)) from exc

    @classmethod
    def from_dataset(cls, ds: Any, path: pathlib.Path) -> SinmodField:
        """Decode an open dataset (opened raw, without auto mask and scale)."""
        dims = ds.dimensions
        for dim in ("xc", "yc", "time"):
            if dim not in dims:
                raise SinmodFormatError(f"{path}: no dimension {dim!r}; not a SINMOD samples file")
        nx, ny = len(dims["xc"]), len(dims["yc"])
        if nx < 1 or ny < 1:
            raise SinmodFormatError(f"{path}: empty horizontal grid ({nx} x {ny})")
        if "time" not in ds.variables:
            raise SinmodFormatError(f"{path}: no variable 'time'")
        times = read_time(ds, "time", path)
        zc = cls._read_layers(ds, path)
        fields = cls._read_fields(ds, path, len(times), zc, ny, nx)
        bathy = cls._read_bathymetry(ds, path, fields, zc)
        locator = cls._make_locator(ds, path, ny, nx)
        out = cls(path, times, zc, bathy, locator, fields)
        out.global_attributes = {k: str(ds.getncattr(k)) for k in ds.ncattrs()}
        return out

    @staticmethod
    def _read_layers(ds: Any, path: pathlib.Path) -> np.ndarray:
        if "zc" in ds.variables:
            zc = decoded(ds, "zc", path)
        elif "LayerDepths" in ds.variables:
            thick = decoded(ds, "LayerDepths", path)
            zc = np.cumsum(thick) - thick / 2.0
        else:
            return np.zeros(0)
        zc = np.atleast_1d(zc).astype(float)
        if zc.size and (not np.all(np.isfinite(zc)) or np.any(np.diff(zc) <= 0)):
            raise SinmodFormatError(f"{path}: layer centre depths are not strictly increasing")
        return zc

    @staticmethod
    def _read_fields(ds: Any, path: pathlib.Path, nt: int, zc: np.ndarray, ny: int,
                     nx: int) -> dict[str, Variable]:
        rename: dict[str, str] = {}
        for canon, names in _ALIASES.items():
            for n in names:
                if n in ds.variables:
                    rename.setdefault(n, canon)
        out: dict[str, Variable] = {}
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
            out[canon] = decode_variable(var, name, canon, path)
        if not out:
            raise SinmodFormatError(
                f"{path}: no field variable with dimensions (time, zc, yc, xc) or (time, yc, xc); "
                "not a SINMOD samples file")
        return out

    @staticmethod
    def _read_bathymetry(ds: Any, path: pathlib.Path, fields: dict[str, Variable],
                         zc: np.ndarray) -> np.ndarray:
        if "depth" in ds.variables and tuple(ds.variables["depth"].dimensions) == ("yc", "xc"):
            bathy = decoded(ds, "depth", path)
            bathy[~(bathy > 0)] = np.nan
            return bathy
        # No bathymetry: the bottom of the deepest layer with data in any 3-D field.
        return bottom_from_layers(fields, zc)

    @staticmethod
    def _make_locator(ds: Any, path: pathlib.Path, ny: int, nx: int) -> Any:
        lats = lons = None
        if "gridLats" in ds.variables and "gridLons" in ds.variables:
            lats = decoded(ds, "gridLats", path)
            lons = decoded(ds, "gridLons", path)
            if lats.shape != (ny, nx) or lons.shape != (ny, nx):
                raise SinmodFormatError(f"{path}: gridLats/gridLons are not (yc, xc) arrays")
            if not (np.all(np.isfinite(lats)) and np.all(np.isfinite(lons))):
                raise SinmodFormatError(f"{path}: gridLats/gridLons have missing values")
        proj = SinmodField._projection_from_attributes(ds)
        if proj is not None and lats is not None and lons is not None:
            off_x, off_y, err = proj.fit_offsets(lats, lons)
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
        if lats is None or lons is None:
            raise SinmodFormatError(
                f"{path}: neither gridLats/gridLons nor polar-stereographic grid attributes")
        if nx < 2 or ny < 2:
            raise SinmodFormatError(f"{path}: a {nx} x {ny} grid without grid attributes")
        return TabulatedGrid(lats, lons)

    @staticmethod
    def _projection_from_attributes(ds: Any) -> PolarStereographic | None:
        names = ("straight_vertical_longitude_from_pole", "latitude_of_projection_origin",
                 "standard_parallel", "horizontal_resolution", "coordinate_north_pole")
        vals = {n: attr(ds, n) for n in names}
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
        mapping = attr(ds, "grid_mapping")
        if isinstance(mapping, str) and mapping in ds.variables:
            r = attr(ds.variables[mapping], "earth_radius")
            if r is not None and float(r) > 0:
                radius = float(r)
        return PolarStereographic(lon0, lat_ts, radius, res, (float(pole[0]), float(pole[1])))
