"""CF z-level reader on synthetic files: 1-D and 2-D lat/lon, Kelvin, positive-up depths,
east/north and grid-relative currents, files without grid mapping or bathymetry, bad metadata."""

from __future__ import annotations

import math
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from oceanserver import CFZLevelField, FieldFormatError, open_field
from oceanserver.field import BELOW_BOTTOM, LAND, OUTSIDE_DOMAIN
from oceanserver.locators import TabulatedGrid

LATS = 63.0 + 0.01 * np.arange(6)
LONS = 8.0 + 0.02 * np.arange(8)
DEPTHS = np.array([0.0, 10.0, 30.0])
T0 = 1_577_836_800.0  # 2020-01-01 00:00 UTC


def truth_c(lat: np.ndarray, lon: np.ndarray, depth: np.ndarray, t: np.ndarray) -> np.ndarray:
    """A field linear in every coordinate, which bilinear/linear interpolation reproduces."""
    return 5.0 + 30.0 * (lat - 63.0) + 10.0 * (lon - 8.0) - 0.02 * depth + (t - T0) / 3600.0


def write_regular(path: Path, *, kelvin: bool = True, positive_up: bool = False,
                  lat_decreasing: bool = False, velocity: str = "eastward") -> Path:
    lats = LATS[::-1] if lat_decreasing else LATS
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("time", 2)
        ds.createDimension("depth", 3)
        ds.createDimension("latitude", lats.size)
        ds.createDimension("longitude", LONS.size)
        t = ds.createVariable("time", "f8", ("time",))
        t.units, t.axis = "hours since 2020-01-01 00:00:00", "T"
        t[:] = [0.0, 2.0]
        z = ds.createVariable("depth", "f4", ("depth",))
        z.units = "m"
        z.positive = "up" if positive_up else "down"
        z[:] = -DEPTHS if positive_up else DEPTHS
        la = ds.createVariable("latitude", "f8", ("latitude",))
        la.units, la.standard_name = "degrees_north", "latitude"
        la[:] = lats
        lo = ds.createVariable("longitude", "f8", ("longitude",))
        lo.units, lo.standard_name = "degrees_east", "longitude"
        lo[:] = LONS
        tt, zz, yy, xx = np.meshgrid(np.array([T0, T0 + 7200.0]), DEPTHS, lats, LONS,
                                     indexing="ij")
        temp = truth_c(yy, xx, zz, tt) + (273.15 if kelvin else 0.0)
        row = {float(v): k for k, v in enumerate(lats)}
        temp[:, :, row[LATS[0]], 0] = np.nan            # a land node (63.00 N 8.00 E)
        temp[:, 2, row[LATS[1]], 1] = np.nan            # a node 10-20 m deep (levels 0, 10)
        v = ds.createVariable("thetao", "f4", ("time", "depth", "latitude", "longitude"),
                              fill_value=np.float32(-999.0))
        v.standard_name = "sea_water_potential_temperature"
        v.units = "K" if kelvin else "degrees_C"
        v[:] = np.ma.masked_invalid(temp)
        names = {"eastward": (("uo", "eastward_sea_water_velocity"),
                              ("vo", "northward_sea_water_velocity")),
                 "plain": (("u", None), ("v", None))}[velocity]
        for (name, std), value in zip(names, (0.3, -0.1), strict=True):
            c = ds.createVariable(name, "f4", ("time", "depth", "latitude", "longitude"),
                                  fill_value=np.float32(-999.0))
            if std:
                c.standard_name = std
            c.units = "m s-1"
            c[:] = np.ma.masked_invalid(np.where(np.isnan(temp), np.nan, value))
    return path


def test_regular_grid_kelvin_east_north(tmp_path) -> None:
    f = open_field(write_regular(tmp_path / "regular.nc"))
    assert isinstance(f, CFZLevelField) and f.units["temperature"] == "degC"
    assert (f.nx, f.ny) == (8, 6)
    rng = np.random.default_rng(0)
    lat = rng.uniform(63.02, 63.05, 200)      # away from the land and shallow nodes
    lon = rng.uniform(8.04, 8.14, 200)
    depth = rng.uniform(0.0, 30.0, 200)
    t = rng.uniform(T0, T0 + 7200.0, 200)
    res = f.sample(["temperature", "u_east", "v_north"], lat, lon, depth, t)
    assert res.ok.all()
    assert np.allclose(res.values["temperature"], truth_c(lat, lon, depth, t), atol=1e-4)
    assert np.allclose(res.values["u_east"], 0.3) and np.allclose(res.values["v_north"], -0.1)
    assert f.centre_latlon_deg() == pytest.approx((63.025, 8.07))


def test_land_bottom_and_outside_without_bathymetry(tmp_path) -> None:
    f = open_field(write_regular(tmp_path / "regular.nc"))
    assert f.sample(["temperature"], 63.0, 8.0, 0.0, T0).status[0] == LAND
    assert f.sample(["temperature"], 62.9, 8.0, 0.0, T0).status[0] == OUTSIDE_DOMAIN
    # node (1, 1) has data at 0 and 10 m: its bottom is half-way to the next level, 20 m
    assert f.bathymetry_m[1, 1] == 20.0 and f.bathymetry_m[2, 2] == 40.0
    here = (LATS[1], LONS[1])
    deep = f.sample(["temperature"], *here, 15.0, T0)
    assert deep.ok[0]
    assert deep.values["temperature"][0] == pytest.approx(
        float(truth_c(LATS[1], LONS[1], 10.0, T0)), abs=1e-4)    # the deepest value holds
    assert f.sample(["temperature"], *here, 25.0, T0).status[0] == BELOW_BOTTOM


def test_positive_up_depths_decreasing_latitudes_and_celsius(tmp_path) -> None:
    base = open_field(write_regular(tmp_path / "a.nc"))
    other = open_field(write_regular(tmp_path / "b.nc", kelvin=False, positive_up=True,
                                     lat_decreasing=True))
    assert list(other.layer_centres_m) == list(DEPTHS)
    rng = np.random.default_rng(1)
    pts = (rng.uniform(63.01, 63.05, 100), rng.uniform(8.02, 8.14, 100),
           rng.uniform(0, 30, 100), rng.uniform(T0, T0 + 7200, 100))
    a = base.sample(["temperature"], *pts)
    b = other.sample(["temperature"], *pts)
    assert np.array_equal(a.status, b.status)
    assert np.allclose(a.values["temperature"][a.ok], b.values["temperature"][b.ok], atol=1e-4)


def test_plain_u_v_on_a_lat_lon_grid_are_east_north(tmp_path) -> None:
    f = open_field(write_regular(tmp_path / "plain.nc", velocity="plain"))
    res = f.sample(["u_east", "v_north"], 63.02, 8.05, 5.0, T0)
    assert res.values["u_east"][0] == pytest.approx(0.3, abs=1e-6)
    assert res.values["v_north"][0] == pytest.approx(-0.1, abs=1e-6)


def write_rotated(path: Path, angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """A curvilinear grid turned ``angle_deg`` from east, 2-D lat/lon, no grid mapping,
    grid-relative currents u = 1, v = 0 (x_/y_sea_water_velocity)."""
    ny, nx, d = 7, 9, 500.0
    jj, ii = np.mgrid[0:ny, 0:nx]
    a = math.radians(angle_deg)
    east = d * (ii * math.cos(a) - jj * math.sin(a))
    north = d * (ii * math.sin(a) + jj * math.cos(a))
    lat = 63.0 + north / 111_200.0
    lon = 8.0 + east / (111_200.0 * np.cos(np.radians(lat)))
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("ocean_time", 1)
        ds.createDimension("eta_rho", ny)
        ds.createDimension("xi_rho", nx)
        t = ds.createVariable("ocean_time", "f8", ("ocean_time",))
        t.units = "seconds since 2020-01-01"
        t[:] = [0.0]
        for name, arr, units in (("lat_rho", lat, "degree_north"),
                                 ("lon_rho", lon, "degree_east")):
            v = ds.createVariable(name, "f8", ("eta_rho", "xi_rho"))
            v.units = units
            v[:] = arr
        temp = ds.createVariable("temp", "f4", ("ocean_time", "eta_rho", "xi_rho"))
        temp.units, temp.coordinates = "Celsius", "lon_rho lat_rho"
        temp[:] = (5.0 + 0.001 * north)[None]
        for name, std, value in (("u", "x_sea_water_velocity", 1.0),
                                 ("v", "y_sea_water_velocity", 0.0)):
            c = ds.createVariable(name, "f4", ("ocean_time", "eta_rho", "xi_rho"))
            c.standard_name, c.units = std, "m/s"
            c[:] = np.full((1, ny, nx), value)
    return lat, lon


def test_rotated_curvilinear_grid_without_mapping(tmp_path) -> None:
    lat, lon = write_rotated(tmp_path / "rot.nc", 30.0)
    f = open_field(tmp_path / "rot.nc")
    assert isinstance(f._locator, TabulatedGrid)
    assert f.layer_centres_m.size == 0
    res = f.sample(["temperature", "u_east", "v_north"], lat[2:5, 2:6], lon[2:5, 2:6], 0.0, T0)
    assert res.ok.all()
    north_m = (lat[2:5, 2:6] - 63.0) * 111_200.0
    assert np.allclose(res.values["temperature"], (5.0 + 0.001 * north_m).ravel(), atol=1e-4)
    assert np.allclose(res.values["u_east"], math.cos(math.radians(30.0)), atol=2e-3)
    assert np.allclose(res.values["v_north"], math.sin(math.radians(30.0)), atol=2e-3)


def test_bad_cf_metadata_is_named(tmp_path) -> None:
    path = write_regular(tmp_path / "bad.nc")
    with netCDF4.Dataset(path, "a") as ds:
        ds["time"].units = "hours"
    with pytest.raises(FieldFormatError, match=r"bad.nc: time has units 'hours'"):
        open_field(path)
    flat = tmp_path / "flat.nc"
    with netCDF4.Dataset(flat, "w") as ds:
        ds.createDimension("y", 2)
        ds.createDimension("x", 2)
        ds.createDimension("z", 2)
        v = ds.createVariable("temperature", "f4", ("z", "y", "x"))
        v.units = "degC"
        v[:] = 1.0
    with pytest.raises(FieldFormatError, match="flat.nc: neither .*no time dimension"):
        open_field(flat)
    with pytest.raises(FieldFormatError, match="flat.nc: not a CF z-level file: .*no time"):
        CFZLevelField.open(flat)
