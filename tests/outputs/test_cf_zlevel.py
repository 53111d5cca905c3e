"""CF z-level reader on a real NorKyst-800m cut: decoding, projection, rotation, detection."""

from __future__ import annotations

import os
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from auvsampler import default_data_file
from oceanserver import (
    CFZLevelField,
    FieldFormatError,
    OceanField,
    SinmodField,
    detect_layout,
    open_field,
)
from oceanserver.field import BELOW_BOTTOM, LAND, OUTSIDE_DOMAIN

CUT = Path(__file__).resolve().parents[1] / "data" / "norkyst_cut.nc"
# the cut's node (j, i) is the embedded SINMOD field's node (j + 0, i + 5): Y 46:66, X 374:398
# of the NorKyst subset against Y 46:78, X 369:401
EMBEDDED_OFFSET_IJ = (5, 0)


@pytest.fixture(scope="module")
def cut() -> CFZLevelField:
    with open_field(CUT) as f:
        yield f


@pytest.fixture(scope="module")
def raw() -> dict:
    """The cut decoded by netCDF4 itself (mask and scale), independent of the reader."""
    with netCDF4.Dataset(CUT) as ds:
        out = {name: ds[name][:] for name in ("temperature", "salinity", "zeta", "u", "v")}
        out.update({name: np.asarray(ds[name][:], float) for name in
                    ("lat", "lon", "h", "depth", "time")})
    return out


def test_detection_and_interface(cut) -> None:
    assert isinstance(cut, CFZLevelField) and isinstance(cut, OceanField)
    assert detect_layout(CUT) == "cf-zlevel"
    assert detect_layout(default_data_file()) == "sinmod"
    assert isinstance(open_field(default_data_file()), SinmodField)
    assert set(cut.variables) == {"temperature", "salinity", "u_east", "v_north", "elevation"}
    assert cut.units["temperature"] == "degC" and cut.units["u_east"] == "m/s"
    assert (cut.nx, cut.ny) == (24, 20)
    assert list(cut.layer_centres_m) == [0.0, 10.0, 50.0]
    assert cut.time_posix_s[0] == 1452729600.0            # 2016-01-14 00:00 UTC
    assert np.all(np.diff(cut.time_posix_s) == 3600.0)


def test_projection_reproduces_the_files_lat_lon(cut, raw) -> None:
    lat, lon = cut.node_latlon_deg()
    assert np.max(np.abs(lat - raw["lat"])) < 2e-5
    assert np.max(np.abs(lon - raw["lon"])) < 2e-5
    fi, fj = cut.grid_index(raw["lat"], raw["lon"])
    jj, ii = np.mgrid[0:cut.ny, 0:cut.nx]
    assert np.max(np.abs(fi - ii)) < 0.01 and np.max(np.abs(fj - jj)) < 0.01


def test_node_values_are_the_files_decoded_values(cut, raw) -> None:
    lat, lon = raw["lat"], raw["lon"]
    for k, depth in enumerate(raw["depth"]):
        for n, t in enumerate(raw["time"]):
            res = cut.sample(["temperature", "salinity"], lat, lon, depth, t)
            for name in ("temperature", "salinity"):
                ref = raw[name][n, k]
                got = res.values[name].reshape(lat.shape)
                sea = ~np.ma.getmaskarray(ref)
                assert np.allclose(got[sea], ref.data[sea], atol=1e-6), (name, k, n)
                # a node without data at this level: no value, or above its bottom (h) the
                # value of its deepest level with data
                for j, i in np.argwhere(~sea & ~np.ma.getmaskarray(raw[name][n, 0])):
                    deepest = raw[name][n, :, j, i].compressed()[-1]
                    value = cut.sample([name], lat[j, i], lon[j, i], depth, t).values[name][0]
                    if depth > raw["h"][j, i]:
                        assert np.isnan(value)
                    else:
                        assert np.isnan(value) or abs(value - deepest) < 1e-6
    res = cut.sample(["elevation"], lat, lon, 0.0, raw["time"][1])
    sea = ~np.ma.getmaskarray(raw["zeta"][1]) & ~np.ma.getmaskarray(raw["temperature"][1, 0])
    assert np.allclose(res.values["elevation"].reshape(lat.shape)[sea], raw["zeta"][1].data[sea],
                       atol=1e-6)


def test_land_bottom_and_outside(cut, raw) -> None:
    land = np.ma.getmaskarray(raw["temperature"][0, 0])
    assert land.sum() == 5
    j, i = np.argwhere(land)[0]
    res = cut.sample(["temperature"], raw["lat"][j, i], raw["lon"][j, i], 0.0, raw["time"][0])
    assert res.status[0] == LAND and np.isnan(res.values["temperature"][0])
    # bathymetry comes from h on the sea nodes
    assert np.allclose(cut.bathymetry_m[~land], raw["h"][~land])
    assert np.all(np.isnan(cut.bathymetry_m[land]))
    jj, ii = np.unravel_index(np.argmin(np.where(land, np.inf, raw["h"])), land.shape)
    deeper = raw["h"][jj, ii] + 5.0
    res = cut.sample(["temperature"], raw["lat"][jj, ii], raw["lon"][jj, ii], deeper,
                     raw["time"][0])
    assert res.status[0] == BELOW_BOTTOM
    far = cut.sample(["temperature"], 60.0, 5.0, 0.0, raw["time"][0])
    assert far.status[0] == OUTSIDE_DOMAIN


def test_grid_relative_currents_are_rotated_to_east_north(cut, raw) -> None:
    """NorKyst's u/v are along the grid's x/y axes; the reader returns east/north components."""
    lat, lon = raw["lat"], raw["lon"]
    res = cut.sample(["u_east", "v_north"], lat, lon, 0.0, raw["time"][2])
    east = res.values["u_east"].reshape(lat.shape)
    north = res.values["v_north"].reshape(lat.shape)
    u, v = raw["u"][2, 0], raw["v"][2, 0]
    ok = ~np.ma.getmaskarray(u) & ~np.ma.getmaskarray(v) & np.isfinite(east)
    assert ok.sum() > 400
    # speed is kept; the direction turns by the grid's angle: lon0 - lon for this
    # polar-stereographic grid (x = rho sin(lon - lon0), y = -rho cos(lon - lon0))
    assert np.allclose(np.hypot(east, north)[ok], np.hypot(u, v)[ok], atol=1e-5)
    a = np.radians(70.0 - lon)
    assert np.allclose(east[ok], (u * np.cos(a) - v * np.sin(a))[ok], atol=2e-4)
    assert np.allclose(north[ok], (u * np.sin(a) + v * np.cos(a))[ok], atol=2e-4)
    assert not np.allclose(east[ok], u[ok], atol=0.01)   # the rotation is not negligible here


def test_cut_agrees_with_the_embedded_sinmod_field(cut) -> None:
    """The embedded field is the same model output re-laid out as SINMOD (0.5 m top layer,
    Kelvin packing, currents rotated by its own converter): surface values agree to
    quantisation and the 0-0.5 m difference."""
    with SinmodField.open(default_data_file()) as emb:
        di, dj = EMBEDDED_OFFSET_IJ
        jj, ii = np.mgrid[0:cut.ny, 0:cut.nx]
        lat, lon = emb.grid_position_latlon_deg(ii + di, jj + dj)
        for t in cut.time_posix_s:
            a = emb.sample(["temperature"], lat, lon, 0.0, t)
            b = cut.sample(["temperature"], lat, lon, 0.0, t)
            assert np.array_equal(a.ok, b.ok) and a.ok.sum() == cut.nx * cut.ny - 5
            ok = a.ok
            assert np.max(np.abs(a.values["temperature"][ok] - b.values["temperature"][ok])) < 0.01
            a = emb.sample(["u_east", "v_north"], lat, lon, 0.0, t)
            b = cut.sample(["u_east", "v_north"], lat, lon, 0.0, t)
            ok = a.ok & b.ok      # currents are masked at a few more coastal nodes
            assert ok.sum() > 450
            for name in ("u_east", "v_north"):
                assert np.max(np.abs(a.values[name][ok] - b.values[name][ok])) < 0.005


NORKYST_ENV = "AUVSAMPLER_NORKYST_FILE"


@pytest.mark.skipif(not os.environ.get(NORKYST_ENV), reason=f"set {NORKYST_ENV} to the "
                    "NorKyst-800m subset to compare the whole embedded area")
def test_full_norkyst_file_at_the_embedded_area() -> None:
    with open_field(os.environ[NORKYST_ENV]) as full, SinmodField.open(default_data_file()) as emb:
        lat, lon = emb.node_latlon_deg()
        fi, fj = full.grid_index(lat, lon)
        jj, ii = np.mgrid[0:32, 0:32]
        assert np.max(np.abs(fi - (ii + 369))) < 0.01 and np.max(np.abs(fj - (jj + 46))) < 0.01
        for t in emb.time_posix_s:
            a = emb.sample(["temperature"], lat, lon, 0.0, t)
            b = full.sample(["temperature"], lat, lon, 0.0, t)
            assert np.array_equal(a.ok, b.ok)
            assert np.max(np.abs(a.values["temperature"][a.ok]
                                 - b.values["temperature"][a.ok])) < 0.01


def test_errors_name_the_file_and_what_is_missing(tmp_path) -> None:
    with pytest.raises(FieldFormatError, match="absent.nc: no such file"):
        open_field(tmp_path / "absent.nc")
    text = tmp_path / "notes.nc"
    text.write_text("temperature,salinity\n1,2\n")
    with pytest.raises(FieldFormatError, match="notes.nc: not a readable netCDF file"):
        open_field(text)
    data = CUT.read_bytes()
    for frac in (0.1, 0.6):
        broken = tmp_path / f"broken{frac}.nc"
        broken.write_bytes(data[: int(len(data) * frac)])
        with pytest.raises(FieldFormatError, match=broken.name) as info:
            open_field(broken)
        assert "\n" not in str(info.value)
    other = tmp_path / "other.nc"
    with netCDF4.Dataset(other, "w") as ds:
        ds.createDimension("x", 3)
        ds.createVariable("wind", "f4", ("x",))[:] = [1, 2, 3]
    with pytest.raises(FieldFormatError, match="neither a SINMOD samples file .* nor a CF "
                       "z-level file .*no temperature or salinity"):
        open_field(other)
    # a CF reader error is a FieldFormatError, the SINMOD reader's a subclass of it
    with pytest.raises(FieldFormatError, match="not a CF z-level file"):
        CFZLevelField.open(other)
