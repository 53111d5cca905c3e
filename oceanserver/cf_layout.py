"""Recognising a CF z-level file from its metadata: which variables and dimensions are what.

A CF z-level file (ROMS z-level output such as NorKyst-800m, CMEMS, HYCOM ...) has field variables
on (time, depth, y, x) or (time, y, x) in any order, a time coordinate with "<unit> since <date>"
units, optionally a depth coordinate (``axis = "Z"``, ``positive``, or ``standard_name = "depth"``),
and latitude/longitude either as 1-D axes or as 2-D arrays on (y, x). Variables are found by
``standard_name`` first, then by common names. Staggered grids (ROMS u/v on their own points) and
terrain-following (s-level) fields are not z-level fields and are not read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from oceanserver.ncdecode import attr, norm_units

# canonical name -> (standard names, common variable names)
_FIELDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "temperature": (("sea_water_potential_temperature", "sea_water_temperature",
                     "sea_water_conservative_temperature", "sea_water_in_situ_temperature"),
                    ("temperature", "temp", "thetao", "votemper", "to", "t", "sst")),
    "salinity": (("sea_water_salinity", "sea_water_practical_salinity",
                  "sea_water_absolute_salinity"),
                 ("salinity", "salt", "so", "vosaline", "sal", "s")),
    "u_east": (("eastward_sea_water_velocity", "surface_eastward_sea_water_velocity"),
               ("u_east", "uo", "water_u", "vozocrtx", "uoe")),
    "v_north": (("northward_sea_water_velocity", "surface_northward_sea_water_velocity"),
                ("v_north", "vo", "water_v", "vomecrty", "von")),
    "u_grid": (("x_sea_water_velocity", "sea_water_x_velocity"), ("u",)),
    "v_grid": (("y_sea_water_velocity", "sea_water_y_velocity"), ("v",)),
    "elevation": (("sea_surface_height_above_geoid", "sea_surface_elevation",
                   "sea_surface_height_above_sea_level", "sea_surface_height"),
                  ("zeta", "zos", "ssh", "elevation", "surf_el", "sossheig")),
}
_BATHYMETRY = (("sea_floor_depth_below_sea_level", "sea_floor_depth",
                "sea_floor_depth_below_geoid", "model_sea_floor_depth_below_geoid"),
               ("h", "bathymetry", "deptho", "bathy", "depth"))
_LAT_UNITS = {"degrees_north", "degree_north", "degree_n", "degrees_n", "degreen", "degreesn"}
_LON_UNITS = {"degrees_east", "degree_east", "degree_e", "degrees_e", "degreee", "degreese"}
_DEPTH_NAMES = {"depth", "z", "deptht", "depthu", "depthv", "lev", "level", "zlev", "z_t"}


class NotCF(Exception):  # noqa: N818 - a verdict, not an error: the caller words the message
    """The dataset is not recognisably a CF z-level file; the message says what is missing."""


@dataclass
class CFLayout:
    """Names of what a CF z-level file holds."""

    lat: str
    lon: str
    latlon_2d: bool
    x_dim: str
    y_dim: str
    time: str
    time_dim: str
    depth: str | None
    depth_dim: str | None
    variables: dict[str, str] = field(default_factory=dict)   # canonical -> file name
    bathymetry: str | None = None
    grid_mapping: str | None = None


def _std(var: Any) -> str:
    return str(attr(var, "standard_name", "")).strip().lower()


def _is_lat(name: str, var: Any) -> bool:
    return (_std(var) in ("latitude", "grid_latitude") and norm_units(attr(var, "units"))
            not in ("rad", "radian", "radians")) or norm_units(attr(var, "units")) in _LAT_UNITS \
        or name.lower() in ("lat", "latitude", "nav_lat")


def _is_lon(name: str, var: Any) -> bool:
    return (_std(var) in ("longitude", "grid_longitude") and norm_units(attr(var, "units"))
            not in ("rad", "radian", "radians")) or norm_units(attr(var, "units")) in _LON_UNITS \
        or name.lower() in ("lon", "longitude", "nav_lon")


def _is_time(name: str, var: Any) -> bool:
    return (str(attr(var, "axis", "")).upper() == "T" or _std(var) == "time"
            or (name.lower() in ("time", "ocean_time", "t") and " since " in str(
                attr(var, "units", ""))))


def _is_depth(name: str, var: Any) -> bool:
    if len(var.dimensions) != 1:
        return False
    if str(attr(var, "axis", "")).upper() == "Z" or _std(var) == "depth":
        return True
    positive = str(attr(var, "positive", "")).lower()
    units = norm_units(attr(var, "units"))
    return positive in ("up", "down") and units in ("m", "meter", "meters", "metre", "metres")


def _pick(ds: Any, canon: str, shapes: set[frozenset[str]], taken: set[str]) -> str | None:
    """The first variable matching a canonical field by standard name, then by name."""
    std_names, names = _FIELDS[canon]
    candidates = [(n, v) for n, v in ds.variables.items()
                  if n not in taken and frozenset(v.dimensions) in shapes]
    for std in std_names:
        for n, v in candidates:
            if _std(v) == std:
                return n
    lowered = {n.lower(): n for n, _ in candidates}
    for name in names:
        if name in lowered and not _std(ds.variables[lowered[name]]):
            return lowered[name]
    return None


def find_layout(ds: Any) -> CFLayout:
    """The layout of an open dataset; raises :class:`NotCF` saying what is missing."""
    variables = ds.variables
    data = None
    for canon in ("temperature", "salinity"):
        std_names, names = _FIELDS[canon]
        for n, v in variables.items():
            if v.ndim >= 3 and (_std(v) in std_names or (not _std(v) and n.lower() in names)):
                data = n
                break
        if data:
            break
    if data is None:
        raise NotCF("no temperature or salinity variable of 3 or more dimensions found by "
                    "standard_name (sea_water_potential_temperature, sea_water_temperature, "
                    "sea_water_salinity, ...) or name")
    dims = tuple(variables[data].dimensions)
    time_dim: str | None = None
    time: str | None = None
    depth_dim: str | None = None
    depth: str | None = None
    for d in dims:
        coord = variables.get(d)
        if coord is None or coord.ndim != 1:
            continue
        if time is None and _is_time(d, coord):
            time_dim, time = d, d
        elif depth is None and (_is_depth(d, coord) or d.lower() in _DEPTH_NAMES):
            depth_dim, depth = d, d
    if time is None or time_dim is None:
        raise NotCF(f"{data} has no time dimension with a time coordinate (axis T or units "
                    "'<unit> since <date>')")
    horizontal = [d for d in dims if d not in (time_dim, depth_dim)]
    if len(horizontal) != 2:
        raise NotCF(f"{data} has dimensions {dims}: expected time, [depth,] y, x")
    lat, lon, two_d = _find_latlon(ds, data, horizontal)
    if two_d:
        y_dim, x_dim = variables[lat].dimensions
    else:
        y_dim, x_dim = variables[lat].dimensions[0], variables[lon].dimensions[0]
    shapes = {frozenset((time_dim, y_dim, x_dim))}
    if depth_dim is not None:
        shapes.add(frozenset((time_dim, depth_dim, y_dim, x_dim)))
    taken: set[str] = set()
    found: dict[str, str] = {}
    for canon in _FIELDS:
        name = _pick(ds, canon, shapes, taken)
        if name is not None:
            found[canon] = name
            taken.add(name)
    bathy = _find_bathymetry(ds, {frozenset((y_dim, x_dim))})
    mapping = attr(variables[data], "grid_mapping")
    mapping = str(mapping) if mapping is not None and str(mapping) in variables else None
    return CFLayout(lat, lon, two_d, x_dim, y_dim, time, time_dim, depth, depth_dim, found,
                    bathy, mapping)


def _find_latlon(ds: Any, data: str, horizontal: list[str]) -> tuple[str, str, bool]:
    variables = ds.variables
    hset = set(horizontal)
    named = str(attr(variables[data], "coordinates", "")).split()
    order = named + [n for n in variables if n not in named]
    lat = lon = None
    for n in order:
        v = variables.get(n)
        if v is None or not set(v.dimensions) <= hset or v.ndim not in (1, 2):
            continue
        if lat is None and _is_lat(n, v):
            lat = n
        elif lon is None and _is_lon(n, v):
            lon = n
    if lat is None or lon is None:
        raise NotCF(f"no latitude/longitude on the dimensions {tuple(horizontal)} of {data} "
                    "(by standard_name, units degrees_north/degrees_east or name)")
    vlat, vlon = variables[lat], variables[lon]
    if vlat.ndim == 2 and vlon.ndim == 2 and set(vlat.dimensions) == hset \
            and vlat.dimensions == vlon.dimensions:
        return lat, lon, True
    if vlat.ndim == 1 and vlon.ndim == 1 and {vlat.dimensions[0], vlon.dimensions[0]} == hset:
        return lat, lon, False
    raise NotCF(f"latitude {lat} {vlat.dimensions} and longitude {lon} {vlon.dimensions} do "
                f"not span the horizontal dimensions {tuple(horizontal)} of {data}")


def _find_bathymetry(ds: Any, shapes: set[frozenset[str]]) -> str | None:
    std_names, names = _BATHYMETRY
    candidates = [(n, v) for n, v in ds.variables.items() if frozenset(v.dimensions) in shapes]
    for std in std_names:
        for n, v in candidates:
            if _std(v) == std:
                return n
    for n, v in candidates:
        if n.lower() in names and not _std(v):
            return n
    return None
