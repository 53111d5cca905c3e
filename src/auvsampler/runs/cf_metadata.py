"""What the CF netCDF files of a run folder say about it: the mission's time origin, the ACDD
global attributes (title, summary, coverage, creator, licence, software, mission) and the
summary flattened into attributes.

Mission times (``time_s``) are seconds from the mission start. An actor's run knows that start
on the vehicle's clock (``mission_start_posix_s`` in summary.json). A simulated mission has no
clock of its own: its start is the ocean-model time its vehicles begin sampling (``[truth]
start`` with ``sampling = "evolving"``, else the truth time), so times in the files are
ocean-model times.
"""

from __future__ import annotations

import functools
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler import __version__
from auvsampler.runs.reader import RunFolder

TIME_UNITS = "seconds since 1970-01-01T00:00:00Z"
FILL_VALUE = np.float32(-999.0)
"""_FillValue of the float variables: land, and times and places without a value."""
STANDARD_NAME_VOCABULARY = "CF Standard Name Table v93"
SOFTWARE = f"auvsampler {__version__}"


def _parse_utc_s(text: str) -> float | None:
    from datetime import UTC, datetime

    try:
        when = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return when.timestamp()


def _first_step_posix_s(config: dict[str, Any]) -> float | None:
    """The first time step of the mission's ocean data file, when the file is still there."""
    path = Path(str(config.get("data", {}).get("file", "")))
    if not path.is_file():
        return None
    from oceanserver import open_field

    try:
        field = open_field(path)
    except (OSError, ValueError):
        return None
    try:
        return float(field.time_posix_s[0])
    finally:
        field.close()


def mission_start_posix_s(run: RunFolder) -> tuple[float, str]:
    """POSIX seconds of mission time 0, and in words what that time is."""
    start = run.summary.get("mission_start_posix_s")
    if isinstance(start, int | float) and math.isfinite(start):
        return float(start), "the vehicle's clock (UTC)"
    truth = run.config.get("truth", {})
    if truth.get("sampling") == "evolving":
        given = str(truth.get("start", "first"))
        at = _first_step_posix_s(run.config) if given == "first" else _parse_utc_s(given)
        if at is not None:
            return at, "ocean-model time: the vehicles sample the model as it evolves"
    if run.truth_time_posix_s is not None and math.isfinite(run.truth_time_posix_s):
        return float(run.truth_time_posix_s), ("ocean-model time: the mission starts at the "
                                               "truth time, whose field the vehicles sample")
    return 0.0, "mission seconds (the run folder holds no time of the mission start)"


def iso_utc(posix_s: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(posix_s))


def iso_duration(seconds: float) -> str:
    """ISO 8601 duration, e.g. ``PT13H0M0S``."""
    s = max(0, round(seconds))
    return f"PT{s // 3600}H{s % 3600 // 60}M{s % 60}S"


def _data_credit(config: dict[str, Any]) -> tuple[str | None, str | None]:
    """The ocean data file's (credit, licence) from its global attributes, when it opens."""
    path = Path(str(config.get("data", {}).get("file", "")))
    if not path.is_file():
        return None, None
    stat = path.stat()
    return _file_credit(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=8)
def _file_credit(path: str, mtime_ns: int, size: int) -> tuple[str | None, str | None]:
    """:func:`_data_credit` of one version of a file (a run's two netCDF files ask alike)."""
    from oceanserver import open_field

    try:
        field = open_field(path)
    except (OSError, ValueError):
        return None, None
    try:
        attrs = field.global_attributes
    finally:
        field.close()
    who = attrs.get("institution") or attrs.get("source")
    licence = attrs.get("license") or attrs.get("licence")
    return (None if who is None else str(who)), (None if licence is None else str(licence))


def global_attributes(run: RunFolder, what: str, *, lat_deg: np.ndarray, lon_deg: np.ndarray,
                      depth_m: np.ndarray, times_posix_s: np.ndarray) -> dict[str, Any]:
    """The CF and ACDD global attributes of a file of ``run`` holding ``what`` (its title's
    words), covering the given positions, depths and times."""
    name = run.scenario
    vehicles = ", ".join(run.vehicles)
    runner = run.summary.get("runner")
    how = ("one vehicle's IMC actor (auvsampler run)" if runner == "imc-actor"
           else "the fast simulator (auvsampler sim)")
    credit, licence = _data_credit(run.config)
    data_file = str(run.config.get("data", {}).get("file", run.summary.get("data_file", "")))
    _, origin = mission_start_posix_s(run)
    attrs: dict[str, Any] = {
        "Conventions": "CF-1.8, ACDD-1.3",
        "title": f"auvsampler mission {name}: {what}",
        "summary": (f"{what[0].upper()}{what[1:]} of the adaptive sampling mission {name!r} "
                    f"with {len(run.vehicles)} vehicle(s) ({vehicles}), run by {how}; sea water "
                    f"temperature mapped by a Gaussian process on a {run.grid.nx} x "
                    f"{run.grid.ny} grid of {run.grid.cell_size_m:g} m cells. Times: {origin}."),
        "keywords": "sea water temperature, adaptive sampling, AUV, Gaussian process",
        "id": f"auvsampler-{name}-{run.path.resolve().name}",
        "naming_authority": "auvsampler",
        "source": SOFTWARE,
        "platform": "autonomous underwater vehicle",
        "processing_level": "model output" if runner != "imc-actor" else "vehicle mission",
        "product_version": __version__,
        "auvsampler_version": __version__,
        "project": "auvsampler",
        "comment": "run folder files: see the auvsampler documentation, docs/file-formats.md",
        "mission": name,
        "mission_file": run.config_text,
        "ocean_data_file": data_file,
        "creator_name": "auvsampler",
        "creator_type": "group",
        "creator_institution": "auvsampler",
        "publisher_name": "auvsampler",
        "license": licence or "see the licence of the ocean data file",
        "standard_name_vocabulary": STANDARD_NAME_VOCABULARY,
        "date_created": iso_utc(time.time()),
        "history": f"{iso_utc(time.time())} written by {SOFTWARE} from the run folder "
                   f"{run.path.resolve().name}",
        "geospatial_lat_units": "degree_north",
        "geospatial_lon_units": "degree_east",
        "geospatial_vertical_units": "m",
        "geospatial_vertical_positive": "down",
    }
    if credit:
        attrs["acknowledgement"] = f"ocean data: {credit}"
    lat, lon = np.asarray(lat_deg, float), np.asarray(lon_deg, float)
    if np.isfinite(lat).any():
        s, n = float(np.nanmin(lat)), float(np.nanmax(lat))
        w, e = float(np.nanmin(lon)), float(np.nanmax(lon))
        attrs.update(geospatial_lat_min=s, geospatial_lat_max=n, geospatial_lon_min=w,
                     geospatial_lon_max=e, geospatial_bounds_crs="EPSG:4326",
                     geospatial_bounds=f"POLYGON(({s:.6f} {w:.6f}, {n:.6f} {w:.6f}, {n:.6f} "
                                       f"{e:.6f}, {s:.6f} {e:.6f}, {s:.6f} {w:.6f}))")
    depth = np.asarray(depth_m, float)
    if np.isfinite(depth).any():
        attrs.update(geospatial_vertical_min=float(np.nanmin(depth)),
                     geospatial_vertical_max=float(np.nanmax(depth)))
    times = np.asarray(times_posix_s, float)
    if np.isfinite(times).any():
        t0, t1 = float(np.nanmin(times)), float(np.nanmax(times))
        attrs.update(time_coverage_start=iso_utc(t0), time_coverage_end=iso_utc(t1),
                     time_coverage_duration=iso_duration(t1 - t0))
    return attrs


def summary_attributes(summary: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """summary.json as flat attributes: ``per_vehicle.lauv-1.mae_final`` = 0.02; lists of
    numbers stay lists, anything else becomes text (JSON for lists of mixed values)."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(summary_attributes(value, f"{name}."))
        elif isinstance(value, bool):
            out[name] = int(value)
        elif isinstance(value, int | float):
            out[name] = value
        elif value is None:
            out[name] = ""
        elif isinstance(value, list) and value and all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            out[name] = list(value)
        else:
            out[name] = value if isinstance(value, str) else json.dumps(value)
    return out
