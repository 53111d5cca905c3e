"""``samples.nc``: every raw sample of a run as a CF-1.8 Discrete Sampling Geometry,
``featureType = "trajectory"``, one trajectory per vehicle (a contiguous ragged array: the
samples of trajectory ``k`` are the ``row_size[k]`` after those of the trajectories before it),
as glider and AUV data centres publish them.

Each sample: its time, latitude, longitude, depth, the measured temperature (sensor noise
included, as the vehicle's map took it), the depth layer it was filed under and its grid cell
(``cell_ix``/``cell_iy`` as in the run folder's samples.csv; _FillValue outside the grid).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from auvsampler.runs.cf_metadata import (
    FILL_VALUE,
    TIME_UNITS,
    global_attributes,
    mission_start_posix_s,
)
from auvsampler.runs.reader import RunFolder

SAMPLES_NC_FILE = "samples.nc"
COORDINATES = "time lat lon depth mission_time layer cell_ix cell_iy"
"""The auxiliary coordinates of the temperature."""
INDEX_FILL = np.int32(-1)


def _order(run: RunFolder) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The vehicles, the samples' row order (by vehicle, then time) and each vehicle's count."""
    samples = run.samples
    if not len(samples):
        return [], np.empty(0, int), np.array([], np.int32)
    vehicle = samples["vehicle"]
    rows_of: dict[str, np.ndarray] = {}  # each listed vehicle's rows, as a mask
    for v in run.vehicles:
        if v not in rows_of:
            rows_of[v] = vehicle == v
    names = [v for v in run.vehicles if rows_of[v].any()]
    unlisted = np.ones(len(vehicle), bool)
    for mask in rows_of.values():
        unlisted &= ~mask
    if unlisted.any():  # names the summary does not list (one pass over their rows only)
        for v in sorted(set(map(str, vehicle[unlisted])) - set(names)):
            names.append(v)
            rows_of[v] = vehicle == v
    rows = [np.flatnonzero(rows_of[v]) for v in names]
    rows = [r[np.argsort(samples["time_s"][r], kind="stable")] for r in rows]
    order = np.concatenate(rows) if rows else np.empty(0, int)
    return names, order, np.array([len(r) for r in rows], np.int32)


def write_samples(run: RunFolder, path: str | Path) -> Path:
    """Write ``samples.nc`` of ``run`` to ``path``; returns the path."""
    import netCDF4

    path = Path(path)
    names, order, counts = _order(run)
    s = run.samples
    start_s, origin = mission_start_posix_s(run)
    pick = (lambda column: s[column][order]) if len(s) else (lambda column: np.empty(0))
    times_s = np.asarray(pick("time_s"), float)
    lat, lon, depth = (np.asarray(pick(c), float) for c in ("lat_deg", "lon_deg", "depth_m"))
    tmp = path.with_name(path.name + ".tmp")
    with netCDF4.Dataset(tmp, "w", format="NETCDF4") as nc:
        attrs = global_attributes(run, "every temperature sample along the vehicles' tracks",
                                  lat_deg=lat, lon_deg=lon, depth_m=depth,
                                  times_posix_s=start_s + times_s)
        attrs.update(featureType="trajectory", cdm_data_type="Trajectory")
        nc.setncatts(attrs)
        nc.createDimension("trajectory", len(names))
        nc.createDimension("obs", len(order))
        v = nc.createVariable("vehicle", str, ("trajectory",))
        v.setncatts({"cf_role": "trajectory_id", "long_name": "vehicle name"})
        for k, name in enumerate(names):
            v[k] = name
        v = nc.createVariable("row_size", "i4", ("trajectory",))
        v.setncatts({"sample_dimension": "obs",
                     "long_name": "number of samples of the vehicle"})
        v[:] = counts
        v = nc.createVariable("time", "f8", ("obs",))
        v.setncatts({"standard_name": "time", "long_name": "time of the sample",
                     "units": TIME_UNITS, "calendar": "standard", "axis": "T",
                     "comment": f"the mission starts at {origin}",
                     "coverage_content_type": "coordinate"})
        v[:] = start_s + times_s
        v = nc.createVariable("mission_time", "f8", ("obs",))
        v.setncatts({"long_name": "time since the mission start", "units": "s",
                     "coverage_content_type": "coordinate"})
        v[:] = times_s
        for name, values, std, units, axis in (
                ("lat", lat, "latitude", "degree_north", "Y"),
                ("lon", lon, "longitude", "degree_east", "X")):
            v = nc.createVariable(name, "f8", ("obs",))
            v.setncatts({"standard_name": std, "long_name": f"{std} of the sample",
                         "units": units, "axis": axis, "coverage_content_type": "coordinate"})
            v[:] = values
        v = nc.createVariable("depth", "f8", ("obs",))
        v.setncatts({"standard_name": "depth", "long_name": "depth of the sample", "units": "m",
                     "positive": "down", "axis": "Z", "coverage_content_type": "coordinate"})
        v[:] = depth
        v = nc.createVariable("temperature", "f4", ("obs",), fill_value=FILL_VALUE,
                              zlib=True, complevel=4)
        v.setncatts({"standard_name": "sea_water_temperature",
                     "long_name": "measured sea water temperature", "units": "degree_C",
                     "coordinates": COORDINATES, "coverage_content_type": "modelResult",
                     "comment": "read from the ocean model at the vehicle's position and "
                     "depth (plus the mission's sensor noise)"})
        v[:] = np.ma.masked_invalid(np.asarray(pick("value_c"), np.float32))
        v = nc.createVariable("layer", "i2", ("obs",))
        depths = ", ".join(f"{d:g}" for d in run.grid.depths_m)
        v.setncatts({"long_name": "index of the mapped depth layer the sample was filed under",
                     "comment": f"layers at {depths} m (map.nc's depth)", "units": "1",
                     "coverage_content_type": "referenceInformation"})
        v[:] = np.asarray(pick("layer"), np.int16)
        for name, column, words in (("cell_ix", "ix", "west of the grid's east edge"),
                                    ("cell_iy", "iy", "north of the grid's south edge")):
            v = nc.createVariable(name, "i4", ("obs",), fill_value=INDEX_FILL)
            v.setncatts({"long_name": f"grid cell of the sample: cells {words}",
                         "units": "1", "coverage_content_type": "referenceInformation"})
            values = np.asarray(pick(column), np.int32)
            v[:] = np.ma.masked_less(values, 0)
    tmp.replace(path)
    return path
