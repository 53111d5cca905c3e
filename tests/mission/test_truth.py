"""A truth the forecast has not seen: ``[truth] file``, ``[truth] displace_m``,
``[data] prior_until``; and the feature metrics (front MAE, front position, excursion set)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from auvsampler import default_data_file
from auvsampler.drive.simulated import run_mission
from auvsampler.mission.assembly import mission_land, open_mission
from auvsampler.mission.config import ConfigError
from auvsampler.mission.features import TruthFeatures, front_mask, largest
from auvsampler.mission.scenarios import load_scenario
from auvsampler.runs.reader import RunFolder
from oceanserver import open_field
from oceanserver.displaced import DisplacedField, displaced

CUT = Path(__file__).resolve().parents[1] / "data" / "norkyst_cut.nc"
SMALL = {"duration_h": 0.5}


def _mission(**settings):
    m = load_scenario("default")
    for key, value in {**SMALL, **settings}.items():
        m = m.with_setting(key, value)
    return m


def _truth_copy(tmp_path: Path, name: str, change) -> Path:
    """A copy of the embedded field with ``change(temperature)`` applied to its temperature
    (time, depth, y, x; Kelvin, masked on land)."""
    path = tmp_path / name
    shutil.copyfile(default_data_file(), path)
    with netCDF4.Dataset(path, "a") as ds:
        temp = ds["temperature"][:]
        changed = change(temp)
        ds["temperature"][:] = np.ma.masked_array(changed.filled(0.0), np.ma.getmaskarray(
            changed))
    return path


def _warm_patch(i0: int, j0: int, kelvin: float):
    def change(temp):
        out = temp.copy()
        out[:, :, j0:j0 + 6, i0:i0 + 6] += kelvin
        return out
    return change


def test_the_vehicles_sample_the_truth_file_and_are_judged_against_it(tmp_path):
    warm = _truth_copy(tmp_path, "warm.nc", lambda t: t + 0.5)
    result = run_mission(_mission(**{"truth.file": str(warm)}), tmp_path / "run")
    run = RunFolder.load(tmp_path / "run")
    forecast = open_mission(_mission())
    # the prior is the forecast's; the truth and every sample half a degree warmer
    np.testing.assert_allclose(run.prior_c, forecast.fields.prior_c, equal_nan=True)
    np.testing.assert_allclose(run.truth_c, forecast.fields.truth_c + 0.5, atol=5e-3,
                               equal_nan=True)
    assert result.summary["mae_prior"] == pytest.approx(
        np.nanmean(np.abs(run.truth_c - run.prior_c)))
    assert result.summary["mae_prior"] > 0.4
    # (0.84x: outside the area measured the map fades back to the forecast, [gp]
    # departure_exponent, so a forecast half a degree cold everywhere is mended where the
    # vehicles went)
    assert result.summary["mae_final"] < 0.9 * result.summary["mae_prior"]
    # where the vehicles measured, the map is half a degree warmer than the forecast; the
    # learned offset says the forecast is half a degree cold (the map does not move the cells
    # no measurement reaches by it: tests/mission/test_map_never_worse.py)
    final = RunFolder.load(tmp_path / "run").snapshots.mean_c["combined"][-1]
    cells = run.cells
    warmer = final[cells["ix"], cells["iy"]] - run.prior_c[cells["ix"], cells["iy"]]
    np.testing.assert_allclose(warmer, 0.5, atol=0.06)
    assert result.summary["gp"]["learned"]["offset_c"] == pytest.approx(0.5, abs=0.05)
    truth = result.summary["truth"]
    assert truth["file"] == str(warm.resolve()) and not truth["from_forecast_file"]
    assert truth["time"] == "2016-01-14T02:00:00Z"
    assert result.summary["data_file"] == str(default_data_file())


def test_no_pre_mission_choice_reads_the_truth(tmp_path):
    """Two truths with the same land: the prior, the forecast steps, the pre-mission GP
    estimate, the amplitude covariate and the first decisions (line direction) are the same."""
    a = _truth_copy(tmp_path, "a.nc", _warm_patch(11, 11, 0.6))
    b = _truth_copy(tmp_path, "b.nc", _warm_patch(16, 17, -0.6))
    runs = {}
    for name, path in (("a", a), ("b", b)):
        mission = _mission(**{"truth.file": str(path), "duration_h": 0.05})
        setup = open_mission(mission)
        model = setup.model_builder()()
        runs[name] = (setup, model, run_mission(mission, tmp_path / name).summary,
                      RunFolder.load(tmp_path / name).decisions)
    (sa, ma, suma, da), (sb, mb, sumb, db) = runs["a"], runs["b"]
    assert not np.allclose(sa.fields.truth_c, sb.fields.truth_c, equal_nan=True)
    np.testing.assert_array_equal(sa.grid.layer_land, sb.grid.layer_land)
    np.testing.assert_array_equal(sa.fields.prior_c, sb.fields.prior_c)
    np.testing.assert_array_equal(sa.fields.steps_c, sb.fields.steps_c)
    assert sa.mission.gp == sb.mission.gp
    assert suma["gp"]["premission"] == sumb["gp"]["premission"]
    np.testing.assert_array_equal(ma.covariate, mb.covariate)

    def first(decisions):
        return [(d["vehicle"], d["waypoint"], d["target"], d.get("notes")) for d in decisions
                if d["iteration"] == 1]
    assert first(da) == first(db) and first(da)
    assert any("lines run" in n for *_, notes in first(da) for n in notes or [])


def test_a_cell_that_is_land_in_either_file_is_land(tmp_path):
    def dry_corner(temp):
        out = temp.copy()
        out[:, :, 10:16, 10:16] = np.ma.masked
        return out
    dry = _truth_copy(tmp_path, "dry.nc", dry_corner)
    forecast = open_mission(_mission())
    both = open_mission(_mission(**{"truth.file": str(dry)}))
    assert not forecast.grid.land.any()
    assert both.grid.land.any()
    assert np.all(np.isnan(both.fields.prior_c[both.grid.land]))
    assert np.all(np.isnan(both.fields.truth_c[both.grid.land]))
    assert np.all(np.isfinite(both.fields.truth_c[~both.grid.land]))
    np.testing.assert_array_equal(mission_land(_mission(**{"truth.file": str(dry)})),
                                  both.grid.land)


def test_a_truth_in_the_other_layout_on_another_model_grid():
    """The NorKyst CF cut as the truth of a mission planned on the SINMOD-layout field."""
    mission = _mission(**{"truth.file": str(CUT), "grid.centre": [63.46, 7.61]})
    setup = open_mission(mission)
    with open_field(CUT) as cut:
        lat, lon = setup.grid.cell_centres_latlon()
        want = cut.sample(["temperature"], lat, lon, 0.5, cut.time_posix_s[-1])
    values = want.values["temperature"].reshape(setup.grid.shape)
    sea = ~setup.grid.land
    np.testing.assert_allclose(setup.fields.truth_c[sea], values[sea])


def test_prior_until_keeps_the_truth_step_out_of_the_prior(tmp_path):
    mission = _mission(**{"data.prior_until": "2016-01-14T01:00:00Z"})
    setup = open_mission(mission)
    everything = open_mission(_mission())
    assert setup.fields.steps_c.shape[0] == 2
    np.testing.assert_array_equal(setup.fields.steps_c, everything.fields.steps_c[:2])
    np.testing.assert_allclose(setup.fields.prior_c, everything.fields.steps_c[:2].mean(axis=0))
    np.testing.assert_array_equal(setup.fields.truth_c, everything.fields.truth_c)
    # the truth (02 UTC) is in no step the prior averages: its error is larger
    assert setup.fields.prior_mae_c() > 1.2 * everything.fields.prior_mae_c()
    summary = run_mission(mission.with_setting("duration_h", 0.05), tmp_path / "r").summary
    assert summary["truth"]["forecast_steps"] == ["2016-01-14T00:00:00Z",
                                                  "2016-01-14T01:00:00Z"]
    assert summary["truth"]["prior_until"] == "2016-01-14T01:00:00Z"


def test_displaced_water_is_the_files_water_moved():
    with open_field(default_data_file()) as field:
        moved = DisplacedField(field, 1500.0, -800.0)
        lat, lon = 63.47, 7.52
        dlat = np.degrees(800.0 / 6_371_000.0)
        dlon = np.degrees(1500.0 / (6_371_000.0 * np.cos(np.radians(lat))))
        here = moved.sample(["temperature"], lat, lon, 0.5, field.time_posix_s[0])
        there = field.sample(["temperature"], lat + dlat, lon - dlon, 0.5,
                             field.time_posix_s[0])
        assert here.values["temperature"][0] == pytest.approx(there.values["temperature"][0])
        batch = moved.sample(["temperature"], np.array([lat, lat]), np.array([lon, lon]), 0.5,
                             field.time_posix_s[0])
        np.testing.assert_allclose(batch.values["temperature"], here.values["temperature"][0])
        c_lat, c_lon = moved.centre_latlon_deg()
        f_lat, f_lon = field.centre_latlon_deg()
        assert c_lat == pytest.approx(f_lat - dlat) and c_lon == pytest.approx(f_lon + dlon)
        assert displaced(field, 0.0, 0.0) is field


def test_a_displaced_truth_moves_the_truth_not_the_prior():
    base, moved = open_mission(_mission()), open_mission(
        _mission(**{"truth.displace_m": [2000.0, 0.0]}))
    np.testing.assert_array_equal(base.fields.prior_c, moved.fields.prior_c)
    # 2 km east is 10 cells of 200 m: ix counts cells west, so the truth at ix is the
    # forecast's truth 10 cells further west, at ix + 10
    np.testing.assert_allclose(moved.fields.truth_c[:-10], base.fields.truth_c[10:], atol=0.02)
    assert moved.fields.prior_mae_c() > 2 * base.fields.prior_mae_c()


@pytest.mark.parametrize("settings, says", [
    ({"truth.time": "2016-01-15T00:00:00Z", "truth.file": "SELF"}, "outside the time axis"),
    ({"truth.displace_m": [90000.0, 0.0]}, "no overlap"),
    ({"truth.file": str(CUT), "grid.depths_m": [0.5, 100.0]}, "another grid"),
    ({"truth.file": "DRY"}, "no sea in common"),
    ({"data.prior_until": "2015-01-01T00:00:00Z"}, "before the first step"),
    ({"truth.file": "MISSING"}, "truth.file"),
])
def test_bad_truths_are_refused_in_one_line_and_nothing_is_written(tmp_path, settings, says):
    paths = {"SELF": str(default_data_file()), "MISSING": str(tmp_path / "no-such.nc")}
    if "DRY" in settings.values():
        paths["DRY"] = str(_truth_copy(tmp_path, "dry.nc",
                                       lambda t: np.ma.masked_all(t.shape, t.dtype)))
    lines = ['name = "bad"\nduration_h = 0.1\n[grid]\nnx = 10\nny = 10\n']
    tables: dict[str, dict[str, object]] = {}
    for key, value in settings.items():
        table, name = key.split(".")
        tables.setdefault(table, {})[name] = paths.get(value, value) if isinstance(
            value, str) else value
    for table, items in tables.items():
        if table == "grid":
            lines[0] += "".join(f"{k} = {json.dumps(v)}\n" for k, v in items.items())
            continue
        lines.append(f"[{table}]\n" + "".join(f"{k} = {json.dumps(v)}\n"
                                              for k, v in items.items()))
    lines.append('[[vehicles]]\nname = "a"\nstart_cell = [0, 0]\n')
    mission_file = tmp_path / "bad.toml"
    mission_file.write_text("\n".join(lines))
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "auvsampler", "sim", str(mission_file), "--out",
                          str(out), "--no-progress"], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2, res.stderr
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and says in err[0], res.stderr
    assert not out.exists()


def test_feature_metrics_on_a_front():
    nx = ny = 40
    x = np.arange(nx)[:, None] * np.ones((1, ny))
    truth = np.tanh((x - 20.0) / 2.0)          # a front along ix = 20
    land = np.zeros(truth.shape, bool)
    feats = TruthFeatures.of_truth(truth, land, 100.0, front_fraction=0.10,
                                   excursion_threshold_c=0.5)
    assert feats.front.sum() == 160
    assert set(np.unique(np.nonzero(feats.front)[0])) <= {18, 19, 20, 21, 22}
    assert feats.front_mae_c(truth) == 0 and feats.front_position_m(truth) == 0
    assert feats.excursion_error(truth) == 0
    shifted = np.tanh((x - 23.0) / 2.0)         # the same front 3 cells (300 m) off
    # the fronts are bands 4 cells wide (ix 18-21 and 21-24): each cell of one is 0-3 cells
    # from the other, 1.5 cells (150 m) on average; twice the shift, twice and more
    assert feats.front_position_m(shifted) == pytest.approx(150.0)
    assert feats.front_position_m(np.tanh((x - 26.0) / 2.0)) == pytest.approx(450.0)
    assert feats.front_mae_c(shifted) > 0.5
    # cells with 0.5 < truth: ix >= 22; shifted: ix >= 25: three columns wrong of 40
    assert feats.excursion_error(shifted) == pytest.approx(3 / 40)
    below = TruthFeatures.of_truth(truth, land, 100.0, excursion_threshold_c="p50",
                                   excursion_side="below")
    assert below.threshold_c == pytest.approx(np.percentile(truth, 50))
    assert below.excursion_error(shifted) == pytest.approx(3 / 40)
    with pytest.raises(ValueError, match="front fraction"):
        front_mask(truth, ~land, 100.0, 0.0)


def test_metrics_summary_report_and_compare_carry_the_features(tmp_path):
    mission = _mission(**{"truth.displace_m": [1000.0, 500.0], "duration_h": 0.3})
    summary = run_mission(mission, tmp_path / "run").summary
    run = RunFolder.load(tmp_path / "run")
    rows = run.metrics_for("combined")
    for column in ("mae_front_c", "front_position_m", "excursion_error"):
        assert np.all(np.isfinite(rows[column]))
    assert summary["mae_front_final"] == pytest.approx(rows["mae_front_c"][-1])
    assert summary["front_position_final_m"] == pytest.approx(rows["front_position_m"][-1])
    assert summary["excursion_error_final"] == pytest.approx(rows["excursion_error"][-1])
    assert summary["excursion_error_final"] < summary["excursion_error_prior"]
    assert summary["truth"]["displace_m"] == [1000.0, 500.0]
    res = subprocess.run([sys.executable, "-m", "auvsampler", "compare", str(tmp_path / "run"),
                          "--json", str(tmp_path / "c.json")], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert "+1.0/+0.5 km" in res.stdout and "front MAE" in res.stdout
    row = json.loads((tmp_path / "c.json").read_text())[0]
    assert row["truth_source"]["displace_m"] == [1000.0, 500.0]
    assert row["mae_front_final_c"] == pytest.approx(summary["mae_front_final"])
    from auvsampler.analysis.report import build_report

    page = build_report(run)
    assert "water moved 1000 m east, 500 m north" in page
    assert "front position error at the end [m]" in page


def test_the_resolved_config_reads_back_with_its_truth(tmp_path):
    warm = _truth_copy(tmp_path, "warm.nc", lambda t: t + 0.1)
    mission = _mission(**{"truth.file": str(warm), "truth.displace_m": [300.0, -200.0],
                          "data.prior_until": "2016-01-14T01:00:00Z",
                          "metrics.excursion_threshold_c": 7.5,
                          "metrics.excursion_side": "below", "duration_h": 0.05})
    run_mission(mission, tmp_path / "run")
    from auvsampler.mission.config_parse import load_mission

    again = load_mission(tmp_path / "run" / "config.toml")
    assert again.truth_path() == warm.resolve()
    assert again.truth.displace_m == (300.0, -200.0)
    assert again.data.prior_until == "2016-01-14T01:00:00Z"
    assert again.metrics.excursion_threshold_c == 7.5
    assert again.metrics.excursion_side == "below"


@pytest.mark.parametrize("key, value, says", [
    ("truth.displace_m", [1.0], "truth.displace_m must be [east, north]"),
    ("truth.displace_m", [1e9, 0.0], "at most 100 km"),
    ("metrics.excursion_threshold_c", "q90", "pNN"),
    ("metrics.excursion_side", "left", "metrics.excursion_side must be one of"),
    ("data.prior_until", "yesterday", "data.prior_until must be an ISO-8601 time"),
    ("truth.file", "", "truth.file must be a non-empty string"),
])
def test_bad_truth_and_metrics_keys_name_themselves(key, value, says):
    with pytest.raises(ConfigError, match=re.escape(says)):
        _mission(**{key: value})


def test_the_largest_cells_are_the_first_of_a_stable_sort_from_the_largest():
    rng = np.random.default_rng(4)
    for values in (rng.integers(0, 5, 300).astype(float),  # many ties at the threshold
                   np.concatenate([rng.normal(size=200), [np.inf, -np.inf, -np.inf, 0.0, -0.0]]),
                   np.zeros(7)):
        for n in (1, 2, 13, values.size - 1, values.size):
            expected = np.argsort(-values, kind="stable")[:n]
            assert sorted(largest(values, n).tolist()) == sorted(expected.tolist())
