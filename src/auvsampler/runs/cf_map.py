"""``map.nc``: a run's temperature map as CF-1.8 / ACDD-1.3 netCDF, for xarray, Panoply, ncview
and ODV.

The GP estimate and its sd per snapshot time and depth layer, the prior and (when the run has
one) the truth per layer, on the mission grid: ``x`` (east) and ``y`` (north) in metres from the
grid's centre in the mission frame (its grid mapping), with every cell centre's latitude and
longitude as 2-D auxiliary coordinates. Land (and a layer below the sea floor) is _FillValue.
``x`` increases eastwards: column ``j`` is the run folder's cell ``ix = nx - 1 - j`` (``cell_ix``
holds it), row ``i`` is ``iy = i``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from auvsampler.grid import WGS84_A_M, MissionGrid, _radii_of_curvature_m
from auvsampler.runs.cf_metadata import (
    FILL_VALUE,
    TIME_UNITS,
    global_attributes,
    mission_start_posix_s,
)
from auvsampler.runs.layout import COMBINED_MODEL
from auvsampler.runs.reader import RunFolder

MAP_FILE = "map.nc"
COORDINATES = "lat lon cell_ix cell_iy"
"""The auxiliary coordinates of every map variable."""
WGS84_INVERSE_FLATTENING = 298.257223563


def map_model(run: RunFolder) -> str | None:
    """The map the file holds: the combined one, else the (one) vehicle's onboard map."""
    models = run.snapshots.models
    if not models:
        return None
    return COMBINED_MODEL if COMBINED_MODEL in models else models[0]


def _volume(values: np.ndarray, n_layers: int, timed: bool = False) -> np.ndarray:
    """``([k,] [n_layers,] nx, ny)`` -> ``([k,] n_layers, ny, nx)`` with x increasing east (a
    one-layer map may come without its layer axis)."""
    a = np.asarray(values, np.float32)
    if a.ndim == 2 + int(timed):  # one layer's map: the first layer (the others unknown)
        a = a[..., None, :, :]
        if n_layers > 1:
            pad = np.full((*a.shape[:-3], n_layers - 1, *a.shape[-2:]), np.nan, np.float32)
            a = np.concatenate([a, pad], axis=-3)
    if a.shape[-3] != n_layers:
        raise ValueError(f"a map of {a.shape[-3]} layers on a grid of {n_layers}")
    a = np.swapaxes(a, -1, -2)  # (..., layers, ny, nx) in ix order
    return a[..., ::-1]  # ix counts west: reversed, x counts east


def _masked(values: np.ndarray, land: np.ndarray) -> np.ma.MaskedArray:
    return np.ma.masked_array(values, mask=~np.isfinite(values) | land)


def _frame_deviation_m(grid: MissionGrid) -> float:
    """Largest distance, over the grid's corners, between the mission frame's east/north and
    the azimuthal equidistant projection about the centre (on the sphere of the mean radius)."""
    r_n, r_e = _radii_of_curvature_m(grid.centre_lat_deg)
    radius = math.sqrt(r_n * r_e)
    lat0 = math.radians(grid.centre_lat_deg)
    half_e, half_n = grid.nx * grid.cell_size_m / 2, grid.ny * grid.cell_size_m / 2
    worst = 0.0
    for e, n in ((half_e, half_n), (-half_e, half_n), (half_e, -half_n), (-half_e, -half_n)):
        lat_deg, lon_deg = grid.east_north_m_to_latlon(e, n)
        lat, dlon = math.radians(float(lat_deg)), math.radians(float(lon_deg)
                                                              - grid.centre_lon_deg)
        cos_c = (math.sin(lat0) * math.sin(lat)
                 + math.cos(lat0) * math.cos(lat) * math.cos(dlon))
        c = math.acos(max(-1.0, min(1.0, cos_c)))
        k = c / math.sin(c) if c > 0 else 1.0
        x = radius * k * math.cos(lat) * math.sin(dlon)
        y = radius * k * (math.cos(lat0) * math.sin(lat)
                          - math.sin(lat0) * math.cos(lat) * math.cos(dlon))
        worst = max(worst, math.hypot(x - e, y - n))
    return worst


def write_map(run: RunFolder, path: str | Path) -> Path:
    """Write ``map.nc`` of ``run`` to ``path``; returns the path."""
    import netCDF4

    grid, path = run.grid, Path(path)
    n_layers = grid.n_layers
    land = _volume(grid.layer_land.astype(np.float32), n_layers) > 0.5
    ix = np.arange(grid.nx)[::-1]
    iy = np.arange(grid.ny)
    east, _ = grid.cell_east_north_m(ix, np.zeros_like(ix))
    _, north = grid.cell_east_north_m(np.zeros_like(iy), iy)
    lat2, lon2 = grid.east_north_m_to_latlon(*np.meshgrid(east, north))
    start_s, origin = mission_start_posix_s(run)
    model = map_model(run)
    snaps = run.snapshots
    if model is None:
        times_s = np.empty(0)
        mean = sd = np.empty((0, n_layers, grid.ny, grid.nx), np.float32)
    else:
        has = np.array([np.isfinite(m).any() for m in snaps.mean_c[model]], bool)
        times_s = np.asarray(snaps.times_s, float)[has]
        mean = _volume(snaps.mean_c[model][has], n_layers, timed=True)
        sd = _volume(snaps.sd_c[model][has], n_layers, timed=True)
    tmp = path.with_name(path.name + ".tmp")
    with netCDF4.Dataset(tmp, "w", format="NETCDF4") as nc:
        nc.setncatts(global_attributes(
            run, "gridded temperature map (GP estimate, sd, prior and truth)",
            lat_deg=lat2, lon_deg=lon2, depth_m=np.asarray(grid.depths_m),
            times_posix_s=start_s + times_s))
        nc.createDimension("time", len(times_s))
        nc.createDimension("depth", n_layers)
        nc.createDimension("y", grid.ny)
        nc.createDimension("x", grid.nx)
        v = nc.createVariable("time", "f8", ("time",))
        v.setncatts({"standard_name": "time", "long_name": "time of the map snapshot",
                     "units": TIME_UNITS, "calendar": "standard", "axis": "T",
                     "comment": f"the mission starts at {origin}",
                     "coverage_content_type": "coordinate"})
        v[:] = start_s + times_s
        v = nc.createVariable("mission_time", "f8", ("time",))
        v.setncatts({"long_name": "time since the mission start", "units": "s",
                     "coverage_content_type": "coordinate"})
        v[:] = times_s
        v = nc.createVariable("depth", "f8", ("depth",))
        v.setncatts({"standard_name": "depth", "long_name": "depth of the mapped layer",
                     "units": "m", "positive": "down", "axis": "Z",
                     "coverage_content_type": "coordinate"})
        v[:] = np.asarray(grid.depths_m, float)
        for name, values, axis, words in (("y", north, "Y", "north"), ("x", east, "X", "east")):
            v = nc.createVariable(name, "f8", (name,))
            v.setncatts({"standard_name": f"projection_{name}_coordinate",
                         "long_name": f"cell centre {words} of the grid centre (mission frame)",
                         "units": "m", "axis": axis, "coverage_content_type": "coordinate"})
            v[:] = values
        for name, values, std, units in (("lat", lat2, "latitude", "degree_north"),
                                         ("lon", lon2, "longitude", "degree_east")):
            v = nc.createVariable(name, "f8", ("y", "x"))
            v.setncatts({"standard_name": std, "long_name": f"{std} of the cell centre",
                         "units": units, "coverage_content_type": "coordinate"})
            v[:] = values
        for name, dim, values, words in (("cell_ix", "x", ix, "west of the east edge"),
                                         ("cell_iy", "y", iy, "north of the south edge")):
            v = nc.createVariable(name, "i4", (dim,))
            v.setncatts({"long_name": f"run folder cell index: cells {words}", "units": "1",
                         "coverage_content_type": "referenceInformation"})
            v[:] = values
        frame = nc.createVariable("mission_frame", "i4")
        r_n, r_e = _radii_of_curvature_m(grid.centre_lat_deg)
        frame.setncatts({
            "grid_mapping_name": "azimuthal_equidistant",
            "latitude_of_projection_origin": grid.centre_lat_deg,
            "longitude_of_projection_origin": grid.centre_lon_deg,
            "false_easting": 0.0, "false_northing": 0.0,
            "semi_major_axis": WGS84_A_M, "inverse_flattening": WGS84_INVERSE_FLATTENING,
            "comment": (
                "the mission grid's local frame: east = dlon * N * cos(lat0), north = dlat * M, "
                f"with the WGS84 radii at the centre (M = {r_n:.1f} m, N = {r_e:.1f} m); it "
                "equals the azimuthal equidistant projection about the centre to within "
                f"{_frame_deviation_m(grid):.1f} m at the grid's corners. lat and lon hold "
                "each cell centre exactly."),
        })
        frame.assignValue(0)
        fields = [("prior", run.prior_c, "prior mean of temperature (ocean model)")]
        if np.isfinite(run.truth_c).any():
            fields.append(("truth", run.truth_c, "true temperature (ocean model at the truth "
                                                 "time)"))
        for name, values, words in fields:
            v = nc.createVariable(name, "f4", ("depth", "y", "x"), fill_value=FILL_VALUE,
                                  zlib=True, complevel=4)
            v.setncatts(_temperature_attrs(words, "area: mean", coordinates=COORDINATES))
            v[:] = _masked(_volume(values, n_layers), land)
        if "truth" in nc.variables and run.truth_time_posix_s is not None:
            t = nc.createVariable("truth_time", "f8")
            t.setncatts({"standard_name": "time", "long_name": "time of the truth field",
                         "units": TIME_UNITS, "calendar": "standard",
                         "coverage_content_type": "coordinate"})
            t.assignValue(float(run.truth_time_posix_s))
            nc.variables["truth"].coordinates = f"truth_time {COORDINATES}"
        who = ("the combined map of every vehicle's samples" if model == COMBINED_MODEL
               else f"the onboard map of {model}")
        for name, values, words, std in (
                ("estimate", mean, "GP estimate of temperature", "sea_water_temperature"),
                ("sd", sd, "GP posterior sd of temperature",
                 "sea_water_temperature standard_error")):
            v = nc.createVariable(name, "f4", ("time", "depth", "y", "x"),
                                  fill_value=FILL_VALUE, zlib=True, complevel=4)
            v.setncatts(_temperature_attrs(words, "time: point area: mean", std,
                                           coordinates=f"mission_time {COORDINATES}"))
            v.comment = f"{who} ({model})"
            if len(times_s):
                v[:] = _masked(values, np.broadcast_to(land, values.shape))
    tmp.replace(path)
    return path


def _temperature_attrs(long_name: str, cell_methods: str,
                       standard_name: str = "sea_water_temperature", *,
                       coordinates: str) -> dict[str, str]:
    return {"standard_name": standard_name, "long_name": long_name, "units": "degree_C",
            "cell_methods": cell_methods, "coordinates": coordinates,
            "grid_mapping": "mission_frame", "coverage_content_type": "modelResult"}
