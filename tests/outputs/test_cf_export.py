"""map.nc and samples.nc: every run folder gets them, they pass the IOOS compliance checker (CF
1.8, ACDD 1.3) with no high-priority failure, and xarray with cf-xarray reads back what the
run's CSV files and snapshots hold."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cf_xarray  # noqa: F401 - registers the .cf accessor
import numpy as np
import pytest
import xarray as xr
from compliance_checker.runner import CheckSuite, ComplianceChecker
from demo_run import write_demo_run

import auvsampler
from auvsampler.cli import main
from auvsampler.runs.reader import RunFolder


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """A short default run (one layer, learning GP) and a short volume run, from `sim`."""
    root = tmp_path_factory.mktemp("cf")
    out = {}
    for name, hours in (("default", "0.4"), ("volume", "0.4")):
        out[name] = root / name
        assert main(["sim", name, "--hours", hours, "--no-progress", "--out",
                     str(out[name])]) == 0
    return out


@pytest.mark.parametrize("kind", ["default", "volume"])
@pytest.mark.parametrize("file", ["map.nc", "samples.nc"])
def test_the_compliance_checker_finds_no_high_priority_failure(runs, kind, file, tmp_path):
    CheckSuite.load_all_available_checkers()
    report = tmp_path / "report.json"
    _, errors = ComplianceChecker.run_checker(
        str(runs[kind] / file), ["cf:1.8", "acdd:1.3"], verbose=0, criteria="normal",
        output_filename=str(report), output_format="json")
    found = json.loads(report.read_text())
    high = {checker: [p for p in result.get("high_priorities", []) if p["value"][0] < p["value"][1]]
            for checker, result in found.items()}
    assert not errors
    assert all(found[c]["high_priorities"] for c in found)  # it did check
    assert not any(high.values()), high  # medium ones (e.g. creator_email) may remain


def _samples_csv(run: RunFolder, vehicle: str):
    return run.samples.select("vehicle", vehicle)


@pytest.mark.parametrize("kind", ["default", "volume"])
def test_samples_nc_is_one_trajectory_per_vehicle_with_the_csv_values(runs, kind):
    run = RunFolder.load(runs[kind])
    ds = xr.open_dataset(runs[kind] / "samples.nc")
    assert ds.attrs["featureType"] == "trajectory"
    assert ds.cf["trajectory_id"].values.tolist() == run.vehicles
    temperature = ds.cf["sea_water_temperature"]
    assert temperature.attrs["units"] == "degree_C"
    start = 0
    origin_s = run.truth_time_posix_s  # a static mission starts at the truth time
    for vehicle, n in zip(run.vehicles, ds["row_size"].values, strict=True):
        rows = slice(start, start + int(n))
        start += int(n)
        csv = _samples_csv(run, vehicle)
        assert int(n) == len(csv) > 0
        np.testing.assert_allclose(temperature.values[rows], csv["value_c"], rtol=0, atol=1e-5)
        np.testing.assert_allclose(ds.cf["latitude"].values[rows], csv["lat_deg"])
        np.testing.assert_allclose(ds.cf["longitude"].values[rows], csv["lon_deg"])
        np.testing.assert_allclose(ds.cf["vertical"].values[rows], csv["depth_m"])
        np.testing.assert_array_equal(ds["layer"].values[rows], csv["layer"])
        np.testing.assert_array_equal(ds["cell_ix"].values[rows], csv["ix"])
        seconds = (ds.cf["time"].values[rows] - np.datetime64("1970-01-01T00:00:00", "ns")
                   ) / np.timedelta64(1, "s")
        np.testing.assert_allclose(seconds, origin_s + csv["time_s"], rtol=0, atol=1e-3)
    assert start == ds.sizes["obs"]


@pytest.mark.parametrize("kind", ["default", "volume"])
def test_map_nc_holds_the_snapshots_prior_and_truth_on_the_grid(runs, kind):
    run = RunFolder.load(runs[kind])
    ds = xr.open_dataset(runs[kind] / "map.nc")
    grid = run.grid
    assert ds.sizes == {"time": len(run.snapshots), "depth": grid.n_layers, "y": grid.ny,
                        "x": grid.nx}
    np.testing.assert_allclose(ds.cf["vertical"].values, grid.depths_m)
    assert set(ds.cf.standard_names["sea_water_temperature"]) == {"estimate", "prior", "truth"}
    assert ds.cf.standard_names["sea_water_temperature standard_error"] == ["sd"]
    assert ds["estimate"].attrs["grid_mapping"] == "mission_frame"
    # every cell where it belongs: its latitude and longitude, its values, land as missing
    for ix, iy in ((0, 0), (grid.nx - 1, 3), (7, grid.ny - 1)):
        cell = {"x": grid.nx - 1 - ix, "y": iy}
        assert int(ds["cell_ix"][cell["x"]]) == ix and int(ds["cell_iy"][cell["y"]]) == iy
        lat, lon = grid.cell_centre_latlon((ix, iy))
        assert float(ds.cf["latitude"][cell["y"], cell["x"]]) == pytest.approx(lat, abs=1e-9)
        assert float(ds.cf["longitude"][cell["y"], cell["x"]]) == pytest.approx(lon, abs=1e-9)
    prior = ds["prior"].transpose("depth", "x", "y").values[:, ::-1, :]  # back to [ix, iy]
    expected = run.prior_c if run.prior_c.ndim == 3 else run.prior_c[None]
    np.testing.assert_allclose(prior, expected, rtol=0, atol=1e-5)  # NaN (land) where NaN
    land = grid.layer_land
    assert np.isnan(prior[land]).all() and np.isfinite(prior[~land]).all()
    # the last map's MAE against the truth is metrics.csv's final combined MAE
    est = ds["estimate"].isel(time=-1)
    mae = float(np.abs(est - ds["truth"]).mean(skipna=True))
    combined = run.metrics_for("combined")
    assert float(ds["mission_time"][-1]) == combined["time_s"][-1]
    assert mae == pytest.approx(combined["mae_c"][-1], abs=2e-6)


def test_a_folder_written_before_is_exported_and_opened_in_python(tmp_path, capsys):
    old = write_demo_run(tmp_path / "old", nx=8, ny=7, legs=3, n_snapshots=2)
    assert not (old / "map.nc").exists()
    for _ in range(2):  # again onto its own files
        assert main(["export", str(old)]) == 0
        assert capsys.readouterr().out.split() == [str(old / "map.nc"), str(old / "samples.nc")]
    plain = tmp_path / "plain"
    shutil.copytree(old, plain)
    for name in ("map.nc", "samples.nc"):
        (plain / name).unlink()
    runs = auvsampler.open_run(plain)  # writes them first
    the_map, samples = runs
    assert (plain / "map.nc").exists() and (plain / "samples.nc").exists()
    summary = json.loads((plain / "summary.json").read_text())
    assert the_map.attrs["mae_final"] == summary["mae_final"] == runs.summary["mae_final"]
    assert samples.attrs["scenario"] == summary["scenario"]
    assert samples.sizes["obs"] == len(RunFolder.load(plain).samples)
    assert main(["export", str(tmp_path / "missing")]) == 2


@pytest.mark.parametrize("kind", ["default", "volume"])
def test_exporting_a_sim_folder_again_gives_the_files_the_sim_wrote(runs, kind, tmp_path):
    """The simulator writes samples.nc from the rows it kept; `export` reads samples.csv."""
    again = tmp_path / kind
    shutil.copytree(runs[kind], again)
    assert main(["export", str(again)]) == 0
    for name in ("map.nc", "samples.nc"):
        with xr.open_dataset(runs[kind] / name) as first, xr.open_dataset(again / name) as second:
            assert set(first.variables) == set(second.variables)
            for var in first.variables:
                assert first[var].dtype == second[var].dtype, var
                np.testing.assert_array_equal(first[var].values, second[var].values, err_msg=var)


def test_samples_nc_holds_vehicles_the_summary_does_not_list_after_those_it_does(runs, tmp_path):
    """A summary edited or cut short: no vehicle's samples are left out of samples.nc."""
    folder = tmp_path / "one-listed"
    shutil.copytree(runs["default"], folder)
    summary = json.loads((folder / "summary.json").read_text())
    listed, other = summary["vehicles"][1], summary["vehicles"][0]
    summary["vehicles"] = [listed, "never-sampled"]
    (folder / "summary.json").write_text(json.dumps(summary))
    assert main(["export", str(folder)]) == 0
    run = RunFolder.load(folder)
    with xr.open_dataset(folder / "samples.nc") as ds:
        assert ds.cf["trajectory_id"].values.tolist() == [listed, other]
        sizes = ds["row_size"].values.tolist()
        assert sizes == [len(_samples_csv(run, listed)), len(_samples_csv(run, other))]
        first = _samples_csv(run, listed)
        np.testing.assert_allclose(ds.cf["latitude"].values[:sizes[0]],
                                   first["lat_deg"][np.argsort(first["time_s"], kind="stable")])
