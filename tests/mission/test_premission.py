"""Pre-mission: grid and land mask on the field, prior, truth, files, command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auvsampler import default_data_file
from auvsampler.cli import main as cli_main
from auvsampler.mission.mission_fields import (
    build_mission_fields,
    mission_grid,
    read_mission,
    temperature_steps_c,
    write_mission,
)
from oceanserver.sinmod import SinmodField

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def field() -> SinmodField:
    return SinmodField.open(default_data_file())


def _at_cells(field, grid, t, depth=0.5):
    lat, lon = grid.cell_centres_latlon()
    res = field.sample(["temperature"], lat, lon, depth, t)
    return res.values["temperature"].reshape(grid.shape)


def test_default_grid_prior_and_truth(field) -> None:
    f = build_mission_fields(field)
    g = f.grid
    assert g.shape == (50, 50) and g.cell_size_m == 200.0
    assert (g.centre_lat_deg, g.centre_lon_deg) == pytest.approx(field.centre_latlon_deg())
    assert f.steps_c.shape == (3, 50, 50)
    for k, t in enumerate(field.time_posix_s):
        np.testing.assert_allclose(f.steps_c[k], _at_cells(field, g, t))
    np.testing.assert_allclose(f.prior_c, f.steps_c.mean(axis=0))
    np.testing.assert_allclose(f.truth_c, _at_cells(field, g, field.time_posix_s[-1]))
    assert f.truth_time_posix_s == field.time_posix_s[-1] and not f.truth_time_clamped
    mae = np.mean(np.abs(f.steps_c.mean(axis=0) - f.steps_c[-1]))
    assert f.prior_mae_c() == pytest.approx(mae)
    assert 0.005 < f.prior_mae_c() < 0.1
    assert f.prior_kind == "model-mean"


def test_flat_prior_and_interpolated_truth_time(field) -> None:
    t = field.time_posix_s
    f = build_mission_fields(field, nx=10, ny=12, prior="flat",
                             truth_time_posix_s=(t[1] + t[2]) / 2)
    assert np.ptp(f.prior_c[f.grid.ocean]) == 0
    assert f.prior_c[0, 0] == pytest.approx(f.steps_c.mean())
    np.testing.assert_allclose(f.truth_c, (f.steps_c[1] + f.steps_c[2]) / 2, atol=1e-9)
    late = build_mission_fields(field, nx=10, ny=12, truth_time_posix_s=t[-1] + 3 * 3600)
    assert late.truth_time_clamped
    np.testing.assert_allclose(late.truth_c, late.steps_c[-1])
    with pytest.raises(ValueError, match="prior"):
        build_mission_fields(field, nx=4, ny=4, prior="guess")


def test_land_mask_from_missing_values(field, tmp_path) -> None:
    # a grid hanging over the south-east corner of the domain, where the land nodes are
    lat, lon = field.grid_position_latlon_deg(23.0, 1.0)
    g = mission_grid(field, nx=30, ny=30, cell_size_m=400.0,
                     centre_latlon_deg=(float(lat), float(lon)))
    temp = _at_cells(field, g, field.time_posix_s[0])
    np.testing.assert_array_equal(g.land, np.isnan(temp))
    assert 0 < g.land.sum() < g.n_cells
    steps = temperature_steps_c(field, g)
    assert np.isnan(steps[:, g.land]).all() and np.isfinite(steps[:, g.ocean]).all()
    f = build_mission_fields(field, nx=30, ny=30, cell_size_m=400.0,
                             centre_latlon_deg=(float(lat), float(lon)))
    assert np.isnan(f.prior_c[g.land]).all() and np.isnan(f.truth_c[g.land]).all()
    assert np.isfinite(f.truth_c[g.ocean]).all()
    with pytest.raises(ValueError, match="no sea cell"):
        build_mission_fields(field, nx=5, ny=5, centre_latlon_deg=(60.0, 5.0))
    with pytest.raises(ValueError, match="land"):
        write_mission(f, tmp_path, {"v": tuple(np.argwhere(g.land)[0])})


def test_write_read_round_trip(field, tmp_path) -> None:
    f = build_mission_fields(field, nx=20, ny=16)
    write_mission(f, tmp_path, data_file="x.nc", credit="someone")
    g, meta = read_mission(tmp_path)
    np.testing.assert_array_equal(g.steps_c, f.steps_c)
    np.testing.assert_array_equal(g.prior_c, f.prior_c)
    np.testing.assert_array_equal(g.truth_c, f.truth_c)
    np.testing.assert_array_equal(g.step_times_posix_s, f.step_times_posix_s)
    assert g.grid.to_dict() == f.grid.to_dict()
    assert (g.truth_time_posix_s, g.truth_time_clamped, g.prior_kind) == (
        f.truth_time_posix_s, f.truth_time_clamped, f.prior_kind)
    assert meta["step_times"][0] == "2016-01-14T00:00:00Z"
    assert meta["truth_time"] == "2016-01-14T02:00:00Z"
    starts = meta["starts"]
    assert starts["lauv-simulator-1"]["cell"] == [0, 0]
    assert starts["lauv-simulator-2"]["cell"] == [0, 15]
    lat, lon = f.grid.cell_centre_latlon((0, 15))
    assert starts["lauv-simulator-2"]["lat_deg"] == pytest.approx(lat)
    assert starts["lauv-simulator-2"]["lon_deg"] == pytest.approx(lon)
    assert meta["credit"] == "someone" and meta["data_file"] == "x.nc"
    with pytest.raises(FileNotFoundError, match="premission"):
        read_mission(tmp_path / "nothing")


def test_command_prints_mae_and_writes_files(tmp_path, capsys) -> None:
    out = tmp_path / "m"
    assert cli_main(["premission", "--out", str(out), "--nx", "24", "--ny", "20",
                     "--truth-time", "2016-01-14T01:30:00Z",
                     "--start", "a=1,1", "--start", "b=2,3"]) == 0
    text = capsys.readouterr().out
    fields, meta = read_mission(out)
    assert f"MAE prior vs truth {fields.prior_mae_c():.5f} degC" in text
    assert "start       a at cell [1, 1]" in text
    assert set(meta["starts"]) == {"a", "b"}
    assert "MET Norway" in meta["credit"]
    assert cli_main(["premission", "--out", str(out), "--truth-time", "soon"]) == 2
    assert "not an ISO-8601" in capsys.readouterr().err


def test_script_wrapper(tmp_path) -> None:
    res = subprocess.run([sys.executable, str(ROOT / "scripts" / "pre_mission.py"), "--out",
                          str(tmp_path), "--nx", "8", "--ny", "8", "--prior", "flat"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "MAE prior vs truth" in res.stdout
    assert json.loads((tmp_path / "mission.json").read_text())["prior_kind"] == "flat"
