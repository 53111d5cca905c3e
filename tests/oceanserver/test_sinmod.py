"""SINMOD reader: decoding, projection, interpolation and every no-value reason."""

from __future__ import annotations

import netCDF4
import numpy as np
import pytest

from auvsampler import default_data_file
from oceanserver.sinmod import (
    BELOW_BOTTOM,
    LAND,
    OUTSIDE_DOMAIN,
    SinmodField,
    SinmodFormatError,
)

DATA = default_data_file()


@pytest.fixture(scope="module")
def field() -> SinmodField:
    with SinmodField.open(DATA) as f:
        yield f


@pytest.fixture(scope="module")
def raw() -> dict:
    """Independent decoding of the packed arrays."""
    out = {}
    with netCDF4.Dataset(DATA) as ds:
        ds.set_auto_maskandscale(False)
        for name in ("temperature", "salinity", "u_east"):
            var = ds[name]
            packed = var[:]
            vals = packed * np.float64(var.scale_factor) + np.float64(var.add_offset)
            vals[packed == var._FillValue] = np.nan
            if name == "temperature":
                assert var.units == "K"
                vals = vals - 273.15
            out[name] = vals
        out["zc"] = ds["zc"][:].astype(float)
        bathy = ds["depth"][:].astype(float)
        bathy[bathy > 1e30] = np.nan
        out["bathy"] = bathy
        out["lats"] = ds["gridLats"][:].astype(float)
        out["lons"] = ds["gridLons"][:].astype(float)
    return out


def node(field: SinmodField, i: float, j: float) -> tuple[float, float]:
    lat, lon = field.grid_position_latlon_deg(i, j)
    return float(lat), float(lon)


def test_metadata(field: SinmodField) -> None:
    assert field.variables == ("temperature", "salinity", "u_east", "v_north", "elevation")
    assert field.units["temperature"] == "degC"
    assert field.units["u_east"] == "m/s"
    assert field.units["elevation"] == "m"
    # 2016-01-14 00:00, 01:00, 02:00 UTC
    np.testing.assert_allclose(field.time_posix_s, 1452729600.0 + 3600.0 * np.arange(3))
    lat, lon = field.centre_latlon_deg()
    assert abs(lat - 63.47) < 0.01 and abs(lon - 7.52) < 0.01


def test_projection_reproduces_grid_lats_lons(field: SinmodField, raw: dict) -> None:
    lat, lon = field.node_latlon_deg()
    # the file stores float32 degrees (about 4e-6 deg resolution) and metre-level rounding
    assert np.max(np.abs(lat - raw["lats"])) < 1e-4
    assert np.max(np.abs(lon - raw["lons"])) < 1e-4
    fi, fj = field.grid_index(raw["lats"], raw["lons"])
    jj, ii = np.mgrid[0:32, 0:32]
    assert np.max(np.abs(fi - ii)) < 0.01 and np.max(np.abs(fj - jj)) < 0.01


@pytest.mark.parametrize("i,j", [(0, 0), (10, 20), (31, 31), (5, 30), (25, 3)])
@pytest.mark.parametrize("k", [0, 3, 8])
@pytest.mark.parametrize("t", [0, 2])
def test_values_at_nodes_equal_decoded_packed_data(field, raw, i, j, k, t) -> None:
    lat, lon = node(field, i, j)
    names = ["temperature", "salinity", "u_east"]
    s = field.sample(names, lat, lon, raw["zc"][k], field.time_posix_s[t])
    assert s.status[0] is None
    for name in names:
        assert s.values[name][0] == pytest.approx(raw[name][t, k, j, i], abs=1e-9)


def test_horizontal_midpoints_are_means(field, raw) -> None:
    i, j, k, t = 12, 14, 0, 1
    z, tt = raw["zc"][k], field.time_posix_s[t]
    temp = raw["temperature"][t, k]
    lat, lon = node(field, i + 0.5, j)
    s = field.sample(["temperature"], lat, lon, z, tt)
    assert s.values["temperature"][0] == pytest.approx((temp[j, i] + temp[j, i + 1]) / 2, abs=1e-6)
    lat, lon = node(field, i + 0.5, j + 0.5)
    s = field.sample(["temperature"], lat, lon, z, tt)
    mean4 = temp[j:j + 2, i:i + 2].mean()
    assert s.values["temperature"][0] == pytest.approx(mean4, abs=1e-6)
    # a quarter of the way: bilinear weights 0.75 / 0.25
    lat, lon = node(field, i + 0.25, j)
    s = field.sample(["temperature"], lat, lon, z, tt)
    expect = 0.75 * temp[j, i] + 0.25 * temp[j, i + 1]
    assert s.values["temperature"][0] == pytest.approx(expect, abs=1e-6)


def test_linear_in_depth_and_first_layer_above_first_centre(field, raw) -> None:
    i, j, t = 8, 20, 0
    lat, lon = node(field, i, j)
    zc = raw["zc"]
    prof = raw["temperature"][t, :, j, i]
    depths = [0.0, 0.2, zc[0], (zc[4] + zc[5]) / 2, zc[6] + 0.3 * (zc[7] - zc[6])]
    s = field.sample(["temperature"], lat, lon, depths, field.time_posix_s[t])
    expect = [prof[0], prof[0], prof[0], (prof[4] + prof[5]) / 2,
              0.7 * prof[6] + 0.3 * prof[7]]
    np.testing.assert_allclose(s.values["temperature"], expect, atol=1e-9)


def test_linear_in_time_and_clamped_outside(field, raw) -> None:
    i, j, k = 20, 10, 2
    lat, lon = node(field, i, j)
    t = field.time_posix_s
    times = [t[0] - 7200.0, t[0], (t[0] + t[1]) / 2, t[1] + 0.25 * (t[2] - t[1]), t[2],
             t[2] + 86400.0]
    s = field.sample(["salinity"], lat, lon, raw["zc"][k], times)
    sal = raw["salinity"][:, k, j, i]
    expect = [sal[0], sal[0], (sal[0] + sal[1]) / 2, 0.75 * sal[1] + 0.25 * sal[2], sal[2],
              sal[2]]
    np.testing.assert_allclose(s.values["salinity"], expect, atol=1e-9)
    assert s.time_clamped.tolist() == [True, False, False, False, False, True]
    assert all(x is None for x in s.status)


def test_land_node_is_land(field, raw) -> None:
    j, i = np.argwhere(np.isnan(raw["bathy"]))[0]
    lat, lon = node(field, i, j)
    s = field.sample(["temperature", "elevation"], lat, lon, 0.5, field.time_posix_s[0])
    assert s.status[0] == LAND
    assert np.isnan(s.values["temperature"][0]) and np.isnan(s.values["elevation"][0])


def test_cell_touching_land_renormalises_or_answers_land(field, raw) -> None:
    # cell between nodes i 23..24, j 1..2: node (j=1, i=23) is land, the others are wet
    assert np.isnan(raw["bathy"][1, 23]) and not np.isnan(raw["bathy"][1:3, 24]).any()
    temp = raw["temperature"][0, 0]
    ax, ay = 0.6, 0.5
    lat, lon = node(field, 23 + ax, 1 + ay)
    s = field.sample(["temperature"], lat, lon, 0.5, field.time_posix_s[0])
    w = {(1, 24): ax * (1 - ay), (2, 23): (1 - ax) * ay, (2, 24): ax * ay}
    expect = sum(wt * temp[jj, ii] for (jj, ii), wt in w.items()) / sum(w.values())
    assert s.status[0] is None
    assert s.values["temperature"][0] == pytest.approx(expect, abs=1e-9)
    # next to the land node most of the weight is on land
    lat, lon = node(field, 23.1, 1.1)
    s = field.sample(["temperature"], lat, lon, 0.5, field.time_posix_s[0])
    assert s.status[0] == LAND and np.isnan(s.values["temperature"][0])


def test_outside_domain(field) -> None:
    t0 = field.time_posix_s[0]
    lat, lon = node(field, -3, 10)
    s = field.sample(["temperature"], [lat, 0.0, 63.47], [lon, 0.0, 9.5], 0.5, t0)
    assert list(s.status) == [OUTSIDE_DOMAIN] * 3
    assert np.isnan(s.values["temperature"]).all()
    # within the outer half cell the edge value holds
    lat, lon = node(field, -0.4, 10)
    s = field.sample(["temperature"], lat, lon, 0.5, t0)
    lat0, lon0 = node(field, 0, 10)
    s0 = field.sample(["temperature"], lat0, lon0, 0.5, t0)
    assert s.status[0] is None
    assert s.values["temperature"][0] == pytest.approx(s0.values["temperature"][0], abs=1e-9)


def test_below_bottom(field, raw) -> None:
    j, i = 0, 0
    bottom = raw["bathy"][j, i]  # about 137 m
    lat, lon = node(field, i, j)
    s = field.sample(["temperature"], lat, lon, [bottom - 5.0, bottom + 1.0, 400.0],
                     field.time_posix_s[0])
    assert s.status[0] is None
    # deeper than the last layer centre above the bottom: that layer's value holds
    last = np.flatnonzero(raw["zc"] <= bottom)[-1]
    assert s.values["temperature"][0] == pytest.approx(raw["temperature"][0, last, j, i])
    assert list(s.status[1:]) == [BELOW_BOTTOM, BELOW_BOTTOM]
    assert np.isnan(s.values["temperature"][1:]).all()


def test_no_fill_value_ever_returned(field) -> None:
    rng = np.random.default_rng(1)
    n = 20_000
    fi = rng.uniform(-1, 32, n)
    fj = rng.uniform(-1, 32, n)
    lat, lon = field.grid_position_latlon_deg(fi, fj)
    depth = rng.uniform(0, 320, n)
    tt = rng.uniform(field.time_posix_s[0] - 3600, field.time_posix_s[-1] + 3600, n)
    s = field.sample(list(field.variables), lat, lon, depth, tt)
    ok = s.ok
    assert 0.3 < ok.mean() < 0.99
    temp = s.values["temperature"]
    assert np.all(np.isfinite(temp[ok])) and np.all(np.isnan(temp[~ok]))
    assert temp[ok].min() > 6.0 and temp[ok].max() < 10.0
    assert np.nanmax(np.abs(s.values["u_east"])) < 3.0
    assert set(s.status[~ok]) <= {LAND, OUTSIDE_DOMAIN, BELOW_BOTTOM}


def test_broadcasting_and_shapes(field) -> None:
    lat, lon = field.centre_latlon_deg()
    s = field.sample(["temperature"], lat, lon, np.array([0.5, 5.0, 20.0]),
                     field.time_posix_s[0])
    assert s.values["temperature"].shape == (3,) and s.status.shape == (3,)
    assert s.time_clamped.shape == (3,)


def test_bad_requests(field) -> None:
    lat, lon = field.centre_latlon_deg()
    t0 = field.time_posix_s[0]
    with pytest.raises(KeyError, match="known: temperature"):
        field.sample(["temprature"], lat, lon, 0.5, t0)
    with pytest.raises(ValueError, match="depth"):
        field.sample(["temperature"], lat, lon, -1.0, t0)
    with pytest.raises(ValueError, match="latitude"):
        field.sample(["temperature"], np.nan, lon, 1.0, t0)
    with pytest.raises(ValueError, match="latitude"):
        field.sample(["temperature"], 95.0, lon, 1.0, t0)
    with pytest.raises(ValueError, match="time"):
        field.sample(["temperature"], lat, lon, 1.0, np.inf)


def test_missing_truncated_and_foreign_files(tmp_path) -> None:
    with pytest.raises(SinmodFormatError, match="no such file"):
        SinmodField.open(tmp_path / "absent.nc")
    text = tmp_path / "text.nc"
    text.write_text("not a netCDF file\n")
    with pytest.raises(SinmodFormatError, match="text.nc"):
        SinmodField.open(text)
    data = DATA.read_bytes()
    for frac in (0.05, 0.5, 0.9):
        cut = tmp_path / f"cut{frac}.nc"
        cut.write_bytes(data[: int(len(data) * frac)])
        with pytest.raises(SinmodFormatError, match=cut.name):
            SinmodField.open(cut)
    other = tmp_path / "other.nc"
    with netCDF4.Dataset(other, "w") as ds:
        ds.createDimension("x", 3)
        ds.createVariable("a", "f4", ("x",))[:] = [1, 2, 3]
    with pytest.raises(SinmodFormatError, match="not a SINMOD"):
        SinmodField.open(other)


def test_file_without_field_variables(tmp_path) -> None:
    stripped = tmp_path / "stripped.nc"
    with netCDF4.Dataset(DATA) as src, netCDF4.Dataset(stripped, "w") as dst:
        for name, dim in src.dimensions.items():
            dst.createDimension(name, None if dim.isunlimited() else len(dim))
        for name in ("time", "xc", "yc", "zc", "depth", "gridLats", "gridLons"):
            v = src[name]
            dst.createVariable(name, v.dtype, v.dimensions)[:] = v[:]
            dst[name].setncatts({k: v.getncattr(k) for k in v.ncattrs() if k != "_FillValue"})
    with pytest.raises(SinmodFormatError, match="no field variable"):
        SinmodField.open(stripped)


def _rewrite(src_path, dst_path, *, celsius: bool = False, rename: dict | None = None,
             drop_grid_attrs: bool = False, drop: tuple = (), hours: bool = False) -> None:
    """Copy of the shipped file: temperature in degC (float), renamed currents, no grid attrs."""
    with netCDF4.Dataset(src_path) as src, netCDF4.Dataset(dst_path, "w") as dst:
        for name, dim in src.dimensions.items():
            dst.createDimension(name, None if dim.isunlimited() else len(dim))
        for key in src.ncattrs():
            if drop_grid_attrs and key in ("coordinate_north_pole", "horizontal_resolution"):
                continue
            dst.setncattr(key, src.getncattr(key))
        rename = rename or {}
        for name, v in src.variables.items():
            if name in drop:
                continue
            new = rename.get(name, name)
            if name == "time" and hours:
                out = dst.createVariable("time", "f8", ("time",))
                out.units = "hours since 2016-01-14 00:00:00"
                out[:] = v[:] * 24.0
                continue
            if name == "temperature" and celsius:
                out = dst.createVariable(new, "f4", v.dimensions, fill_value=np.float32(-999.0))
                data = v[:]
                out[:] = np.ma.filled(data - 273.15, -999.0)
                out.units = "Celsius"
                continue
            fill = v.getncattr("_FillValue") if "_FillValue" in v.ncattrs() else None
            out = dst.createVariable(new, v.dtype, v.dimensions, fill_value=fill)
            out.setncatts({k: v.getncattr(k) for k in v.ncattrs() if k != "_FillValue"})
            v.set_auto_maskandscale(False)
            out.set_auto_maskandscale(False)
            out[...] = v[...]


def test_celsius_renamed_currents_and_tabulated_grid(field, tmp_path) -> None:
    path = tmp_path / "variant.nc"
    _rewrite(DATA, path, celsius=True, rename={"u_east": "u-velocity", "v_north": "v-velocity"},
             drop_grid_attrs=True)
    with SinmodField.open(path) as variant:
        assert "u_east" in variant.variables and "v_north" in variant.variables
        assert variant.units["temperature"] == "degC"
        rng = np.random.default_rng(3)
        fi, fj = rng.uniform(0.5, 30.5, 300), rng.uniform(0.5, 30.5, 300)
        lat, lon = field.grid_position_latlon_deg(fi, fj)
        args = (lat, lon, rng.uniform(0, 30, 300), field.time_posix_s[1])
        a = field.sample(["temperature", "u_east"], *args)
        b = variant.sample(["temperature", "u_east"], *args)
        assert list(a.status) == list(b.status)
        ok = a.ok
        # the gridLats-based locator agrees with the projection to a few metres
        np.testing.assert_allclose(b.values["temperature"][ok], a.values["temperature"][ok],
                                   atol=2e-3)
        np.testing.assert_allclose(b.values["u_east"][ok], a.values["u_east"][ok], atol=2e-3)
        c = variant.centre_latlon_deg()
        assert c == pytest.approx(field.centre_latlon_deg(), abs=1e-4)


def test_single_point_path_matches_batch_path(field) -> None:
    rng = np.random.default_rng(5)
    m = 3000
    fi, fj = rng.uniform(-1, 32, m), rng.uniform(-1, 32, m)
    lat, lon = field.grid_position_latlon_deg(fi, fj)
    depth = rng.choice([0.0, 0.5, 3.0, 20.0, 60.0, 130.0, 280.0, 320.0], m) + rng.uniform(0, 2, m)
    tt = rng.uniform(field.time_posix_s[0] - 3600, field.time_posix_s[-1] + 3600, m)
    names = list(field.variables)
    batch = field.sample(names, lat, lon, depth, tt)
    assert {None, LAND, BELOW_BOTTOM, OUTSIDE_DOMAIN} <= set(batch.status)
    for k in range(m):
        one = field.sample(names, float(lat[k]), float(lon[k]), float(depth[k]), float(tt[k]))
        assert one.status[0] == batch.status[k]
        assert bool(one.time_clamped[0]) == bool(batch.time_clamped[k])
        for name in names:
            np.testing.assert_allclose(one.values[name], batch.values[name][k:k + 1], atol=1e-9)


def test_layers_from_layer_depths_bottom_from_layers_and_hours(field, tmp_path) -> None:
    path = tmp_path / "nozc.nc"
    _rewrite(DATA, path, drop=("zc", "depth"), hours=True)
    with SinmodField.open(path) as variant:
        np.testing.assert_allclose(variant.time_posix_s, field.time_posix_s)
        np.testing.assert_allclose(variant.layer_centres_m, field.layer_centres_m)
        # without bathymetry the bottom is that of the deepest layer with data
        assert np.array_equal(np.isnan(variant.bathymetry_m), np.isnan(field.bathymetry_m))
        lat, lon = node(field, 0, 0)  # bathymetry 137 m: layers down to the 100-150 m layer
        s = variant.sample(["temperature"], lat, lon, [120.0, 149.0, 151.0], field.time_posix_s[0])
        assert list(s.status) == [None, None, BELOW_BOTTOM]
        rng = np.random.default_rng(4)
        la, lo = field.grid_position_latlon_deg(rng.uniform(0, 31, 500), rng.uniform(0, 31, 500))
        a = field.sample(["salinity"], la, lo, 2.0, field.time_posix_s[2])
        b = variant.sample(["salinity"], la, lo, 2.0, field.time_posix_s[2])
        np.testing.assert_allclose(a.values["salinity"], b.values["salinity"], equal_nan=True)
