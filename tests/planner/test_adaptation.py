"""The default mission adapts to the field: two fields on the same grid and land mask, with
their variability running different ways, lead the same mission to different paths."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import netCDF4
import numpy as np

from auvsampler.drive.simulated import run_mission
from auvsampler.mission.config_parse import mission_from_dict
from auvsampler.mission.scenarios import load_scenario

LATS = 63.40 + 0.002 * np.arange(30)   # about 220 m apart
LONS = 8.00 + 0.0045 * np.arange(30)   # about 225 m apart
LAND = (slice(0, 3), slice(26, 30))    # a corner of land, the same in both files


def write_front(path: Path, moving: str) -> Path:
    """A CF z-level file with a front that moves east (``"x"``) or north (``"y"``) between its
    three hourly steps."""
    yy, xx = np.meshgrid(np.arange(LATS.size), np.arange(LONS.size), indexing="ij")
    coord = xx if moving == "x" else yy
    steps = np.stack([8.0 + 0.5 * np.tanh((coord - 12.0 - 3.0 * k) / 3.0) for k in range(3)])
    steps[:, LAND[0], LAND[1]] = np.nan
    with netCDF4.Dataset(path, "w") as ds:
        for name, size in (("time", 3), ("depth", 2), ("lat", LATS.size), ("lon", LONS.size)):
            ds.createDimension(name, size)
        t = ds.createVariable("time", "f8", ("time",))
        t.units, t.axis = "hours since 2020-01-01 00:00:00", "T"
        t[:] = [0.0, 1.0, 2.0]
        z = ds.createVariable("depth", "f4", ("depth",))
        z.units, z.positive = "m", "down"
        z[:] = [0.0, 20.0]
        for name, values, units in (("lat", LATS, "degrees_north"), ("lon", LONS, "degrees_east")):
            v = ds.createVariable(name, "f8", (name,))
            v.units, v.standard_name = units, "latitude" if name == "lat" else "longitude"
            v[:] = values
        temp = ds.createVariable("temperature", "f4", ("time", "depth", "lat", "lon"),
                                 fill_value=np.float32(-999.0))
        temp.standard_name, temp.units = "sea_water_potential_temperature", "degree_Celsius"
        temp[:] = np.ma.masked_invalid(np.repeat(steps[:, None], 2, axis=1))
    return path


def mission_on(path: Path, hours: float = 3.0):
    raw = copy.deepcopy(load_scenario("default").raw)
    raw["data"] = {"file": str(path)}
    raw["grid"].update(nx=24, ny=24, cell_size_m=200.0)
    raw["duration_h"] = hours
    raw["sensor"] = {"noise_sd_c": 0.005}
    raw["vehicles"][0]["start_cell"] = [0, 0]
    raw["vehicles"][1]["start_cell"] = [0, 23]
    return mission_from_dict(raw, source="adaptation test")


def run_and_read(path: Path, out: Path) -> tuple[set[tuple[int, int]], list[str]]:
    run_mission(mission_on(path), out)
    cells = set()
    for line in (out / "cells.csv").read_text().splitlines()[1:]:
        parts = line.split(",")
        cells.add((int(parts[3]), int(parts[4])))
    notes = [n for line in (out / "decisions.jsonl").read_text().splitlines()
             for n in json.loads(line).get("notes", [])]
    return cells, notes


def test_the_same_mission_takes_different_paths_on_differently_structured_fields(tmp_path):
    east = write_front(tmp_path / "front-moving-east.nc", "x")
    north = write_front(tmp_path / "front-moving-north.nc", "y")
    cells_e, notes_e = run_and_read(east, tmp_path / "run-east")
    cells_n, notes_n = run_and_read(north, tmp_path / "run-north")
    # lines run the way the field changes: across a front that moves east, lines run east-west
    assert "lines run east-west" in notes_e and "lines run north-south" in notes_n
    overlap = len(cells_e & cells_n) / len(cells_e | cells_n)
    assert overlap < 0.6
    # and the learned model differs too
    summary_e = json.loads((tmp_path / "run-east" / "summary.json").read_text())
    summary_n = json.loads((tmp_path / "run-north" / "summary.json").read_text())
    assert summary_e["gp"]["refits"] and summary_n["gp"]["refits"]
    assert summary_e["gp"]["learned"] != summary_n["gp"]["learned"]
