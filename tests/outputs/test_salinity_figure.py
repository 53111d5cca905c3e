"""The salinity figure: the water the vehicles sampled, read again from the mission's ocean
data file, at each sample's position, depth and ocean-model time; left out, with the reason,
for a file without salinity or one no longer on the machine."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from ocean_variants import embedded_ocean, write_cf

from auvsampler import default_data_file
from auvsampler.analysis.plot_data import NothingToPlotError
from auvsampler.analysis.salinity_figure import fig_salinity, run_salinity
from auvsampler.analysis.style import salinity_cmap
from auvsampler.cli import main
from auvsampler.runs.reader import RunFolder
from oceanserver import open_field

HOURS = "0.3"


def _sim(out: Path, *extra: str) -> Path:
    assert main(["sim", *extra, "--hours", HOURS, "--no-progress", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _sim(tmp_path_factory.mktemp("salinity") / "run")


def _reference(run: RunFolder, vehicle: str, t_s: np.ndarray, times: object) -> np.ndarray:
    """The salinity of the data file at the samples of ``vehicle`` taken at ``t_s``."""
    rows = run.samples.select("vehicle", vehicle)
    pick = np.isin(rows["time_s"], t_s)
    field = open_field(default_data_file())
    try:
        when = times(rows["time_s"][pick]) if callable(times) else times
        res = field.sample(["salinity"], rows["lat_deg"][pick], rows["lon_deg"][pick],
                           rows["depth_m"][pick], when)
        return np.asarray(res.values["salinity"], float)
    finally:
        field.close()


def test_salinity_along_each_track_is_the_truth_water_at_its_samples(sim_run: Path):
    run = RunFolder.load(sim_run)
    sal = run_salinity(run)
    assert set(sal.along_track) == set(run.vehicles)
    for vehicle in run.vehicles:
        t_s, values, _ = sal.along_track[vehicle]
        ref = _reference(run, vehicle, t_s, run.truth_time_posix_s)
        assert ref.shape == values.shape and len(values) > 100
        np.testing.assert_allclose(values, ref, rtol=0, atol=1e-9)
        assert values.min() > 30.0 and values.max() < 36.0 and np.ptp(values) > 0.01
    assert sal.units and sal.depth_m == pytest.approx(0.5)
    sea = ~run.grid.land
    assert np.isfinite(sal.map_values[sea]).all()
    assert np.isnan(sal.map_values[run.grid.land]).all()


def test_an_evolving_truth_is_read_at_each_sample_s_own_model_time(tmp_path: Path):
    mission = tmp_path / "evolving.toml"
    text = (Path(default_data_file()).parents[1] / "scenarios" / "default.toml").read_text()
    mission.write_text(text.replace('[truth]\ntime = "last"',
                                    '[truth]\ntime = "last"\nsampling = "evolving"'))
    assert 'sampling = "evolving"' in mission.read_text()
    run = RunFolder.load(_sim(tmp_path / "run", str(mission)))
    sal = run_salinity(run)
    start = float(open_field(default_data_file()).time_posix_s[0])
    vehicle = run.vehicles[0]
    t_s, values, _ = sal.along_track[vehicle]
    ref = _reference(run, vehicle, t_s, lambda t: start + np.asarray(t, float))
    np.testing.assert_allclose(values, ref, rtol=0, atol=1e-9)
    static = _reference(run, vehicle, t_s, run.truth_time_posix_s)
    assert np.abs(values - static).max() > 1e-4  # not the truth time's water


def test_the_figure_maps_the_salinity_and_draws_each_vehicle_in_time(sim_run: Path):
    run = RunFolder.load(sim_run)
    fig = fig_salinity(run)
    maps = [ax for ax in fig.axes if ax.images]
    assert len(maps) == 1 and maps[0].images[0].cmap.name == salinity_cmap().name
    in_time = [ax for ax in fig.axes if "along its track" in ax.get_title(loc="left")]
    assert [ax.get_title(loc="left").split(":")[0] for ax in in_time] == run.vehicles
    assert all(len(ax.get_lines()) == 1 for ax in in_time)
    assert in_time[-1].get_xlabel() == "mission time [h]"


def test_a_data_file_without_salinity_leaves_the_figure_out_with_the_reason(tmp_path: Path,
                                                                             capsys):
    data = write_cf(embedded_ocean(), tmp_path / "temperature-only.nc")
    run_dir = _sim(tmp_path / "run", "--data", str(data))
    with pytest.raises(NothingToPlotError, match="temperature-only.nc has no salinity"):
        run_salinity(RunFolder.load(run_dir))
    capsys.readouterr()
    assert main(["plot", str(run_dir), "--out", str(tmp_path / "figs"), "--dpi", "40"]) == 0
    assert "skipped salinity: the ocean data file temperature-only.nc has no salinity" in (
        capsys.readouterr().err)
    assert (tmp_path / "figs" / "measured.png").exists()
    assert not (tmp_path / "figs" / "salinity.png").exists()


def test_a_data_file_no_longer_on_the_machine_is_named(sim_run: Path, tmp_path: Path):
    moved = tmp_path / "run"
    shutil.copytree(sim_run, moved)
    config = moved / "config.toml"
    original = str(Path(default_data_file()).resolve())
    text = config.read_text()
    assert original in text
    config.write_text(text.replace(original, str(tmp_path / "elsewhere.nc")))
    with pytest.raises(NothingToPlotError, match="elsewhere.nc is not on this machine"):
        run_salinity(RunFolder.load(moved))
