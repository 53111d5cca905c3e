"""The quality benchmark: paired ratios from sweep runs, its JSON, mission areas."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import statistics
import tomllib
from pathlib import Path

import pytest
from quality_fields import FieldCase, file_case
from quality_paired import area_report, overall

from auvsampler import default_data_file
from auvsampler.mission.config import ConfigError
from auvsampler.sweep.aggregate import RunRecord
from auvsampler.sweep.plan import base_mission, build_plan

distributed = pytest.importorskip("distributed")

T975_DF1 = 12.706204736174698  # t(0.975, 1) from statistical tables
RATIO_KEYS = ("ratio_final_vs_lawnmower", "ratio_time_mean_vs_lawnmower",
              "ratio_hotspot_vs_lawnmower", "ratio_final_vs_thesis_sim06")
ROOT = Path(__file__).resolve().parents[2]


def benchmark_script(name: str):
    """A script of ``benchmarks/`` loaded as a module (the folder is not a package)."""
    spec = importlib.util.spec_from_file_location(f"bench_{name}", ROOT / "benchmarks" /
                                                  f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _bench():
    return benchmark_script("quality")


def _summary(out: Path, area: str, case: str, seed: int) -> dict:
    path = out / area / "runs" / case / f"seed-{seed}" / "summary.json"
    return json.loads(path.read_text(encoding="utf-8"))


def _by_hand(out: Path, area: str, case: str, base: str, key: str) -> tuple[float, float]:
    ratios = [_summary(out, area, case, k)[key] / _summary(out, area, base, k)[key]
              for k in (0, 1)]
    return statistics.mean(ratios), T975_DF1 * statistics.stdev(ratios) / math.sqrt(2)


def test_benchmark_on_a_data_file_pairs_seeds_and_resumes(scheduler, tmp_path, capsys):
    bench = _bench()
    out, doc_path = tmp_path / "bench", tmp_path / "q.json"
    copy = tmp_path / "copy.nc"
    shutil.copyfile(default_data_file(), copy)
    args = ["--fields", str(default_data_file()), str(copy), "--seeds", "2", "--hours", "0.2",
            "--methods", "no-comms", "--out", str(out), "--json", str(doc_path),
            "--scheduler", scheduler, "--no-progress"]
    assert bench.main(args) == 0
    printed = capsys.readouterr().out
    doc = json.loads(doc_path.read_text(encoding="utf-8"))
    area = "samples_2016.01.14"
    assert list(doc["fields"]) == [area, "copy"]
    assert doc["methods"] == ["default", "lawnmower", "thesis-sim06", "no-comms"]
    # both areas ran every run (the same field: the same figures)
    assert doc["fields"]["copy"]["methods"] == doc["fields"][area]["methods"]
    assert doc["fields"]["copy"]["data_file"] == str(copy.resolve())
    entry = doc["fields"][area]
    for key, (metric, base) in zip(RATIO_KEYS, [("mae_final", "lawnmower"),
                                                ("mae_time_mean", "lawnmower"),
                                                ("mae_hotspot_final", "lawnmower"),
                                                ("mae_final", "thesis-sim06")], strict=True):
        mean, half = _by_hand(out, area, "default", base, metric)
        assert entry[key]["mean"] == pytest.approx(mean, rel=1e-12)
        low, high = entry[key]["ci95"]
        assert (high - low) / 2 == pytest.approx(half, rel=1e-9)
        assert entry[key]["n"] == 2
        assert doc["overall"][key] == pytest.approx(mean, rel=1e-12)
        extra = entry["methods"]["no-comms"][key]
        assert extra["mean"] == pytest.approx(_by_hand(out, area, "no-comms", base, metric)[0])
    assert doc["overall"]["worst_ratio_final_vs_lawnmower"] == pytest.approx(
        entry["ratio_final_vs_lawnmower"]["mean"])
    for method in doc["methods"]:
        distances = [_summary(out, area, method, k)["distance_m"] for k in (0, 1)]
        assert entry["distance_m"][method] == pytest.approx(statistics.mean(distances))
        assert entry["methods"][method]["mae_final_mean"] == pytest.approx(
            statistics.mean(_summary(out, area, method, k)["mae_final"] for k in (0, 1)))
    # the same seed of every method: the same noise seed and launch cells
    for k in (0, 1):
        configs = [tomllib.loads((out / area / "runs" / m / f"seed-{k}" / "config.toml")
                                 .read_text(encoding="utf-8")) for m in doc["methods"]]
        assert {c["seed"] for c in configs} == {k}
        assert len({str([v["start_cell"] for v in c["vehicles"]]) for c in configs}) == 1
    assert "final/lawn" in printed and "thesis-sim06" in printed and "wall time" in printed
    assert f"{entry['distance_m']['lawnmower'] / 1e3:.1f}" in printed
    # a second invocation reads the runs back
    assert bench.main(args) == 0
    assert "16 runs already" in capsys.readouterr().out
    again = json.loads(doc_path.read_text(encoding="utf-8"))
    assert again["fields"] == doc["fields"] and again["runs_run"] == 0


def test_benchmark_refuses_bad_input_in_one_line(tmp_path, capsys):
    bench = _bench()
    base = ["--json", str(tmp_path / "q.json"), "--out", str(tmp_path / "o")]
    assert bench.main(["--fields", str(tmp_path / "none.nc"), *base]) == 2
    assert bench.main(["--fields", "embedded", "--seeds", "1", *base]) == 2
    assert bench.main(["--fields", "embedded", "embedded", *base]) == 2
    assert bench.main(["--fields", "embedded", "--methods", "no-such", *base]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 4 and all(e.startswith("quality: ") for e in errors)
    assert "no data file" in errors[0] and "--seeds" in errors[1]
    assert "no-such" in errors[3]
    assert not (tmp_path / "q.json").exists()


def _records(area_ratios: dict[str, list[float]]) -> list[RunRecord]:
    out = []
    for case, values in area_ratios.items():
        for seed, v in enumerate(values):
            summary = {"mae_final": v, "mae_time_mean": 2 * v, "mae_hotspot_final": 3 * v,
                       "distance_m": 1000.0 * (seed + 1)}
            out.append(RunRecord(case, seed, Path("."), summary))
    return out


def test_overall_is_the_mean_of_area_means_and_names_the_worst_area():
    methods = ["default", "lawnmower", "thesis-sim06"]
    a = area_report(_records({"default": [2.0, 3.0, 4.0], "lawnmower": [1.0, 2.0, 2.0],
                              "thesis-sim06": [4.0, 6.0, 8.0]}), methods, "default")
    b = area_report(_records({"default": [1.0, 1.0], "lawnmower": [2.0, 4.0, 9.0],
                              "thesis-sim06": [2.0, 2.0]}), methods, "default")
    # area a: ratios 2, 1.5, 2 -> 11/6; area b pairs seeds 0 and 1 only: 0.5, 0.25 -> 0.375
    assert a["ratio_final_vs_lawnmower"]["mean"] == pytest.approx(11 / 6)
    assert b["ratio_final_vs_lawnmower"]["n"] == 2
    assert b["ratio_final_vs_lawnmower"]["mean"] == pytest.approx(0.375)
    assert a["ratio_final_vs_thesis_sim06"]["mean"] == pytest.approx(0.5)
    assert a["ratio_final_vs_thesis_sim06"]["ci95"] == pytest.approx([0.5, 0.5])
    assert a["distance_m"]["lawnmower"] == pytest.approx(2000.0)
    doc = overall({"a": a, "b": b}, methods, "default")
    assert doc["ratio_final_vs_lawnmower"] == pytest.approx((11 / 6 + 0.375) / 2)
    assert doc["ratio_time_mean_vs_lawnmower"] == pytest.approx((11 / 6 + 0.375) / 2)
    assert doc["worst_ratio_final_vs_lawnmower"] == pytest.approx(11 / 6)
    assert doc["worst_field"] == "a"
    assert doc["methods"]["thesis-sim06"]["ratio_final_vs_lawnmower"] == pytest.approx(
        (11 / 3 + 0.75) / 2)
    assert "ratio_final_vs_lawnmower" not in a["methods"]["lawnmower"]


def test_an_area_places_every_scenario_on_its_grid_and_launch_cells(tmp_path):
    from oceanserver import open_field

    data = default_data_file()
    centre = open_field(data).centre_latlon_deg()
    case = FieldCase("corner", data, centre, ((97, 97), (50, 50)))
    big = [("grid.nx", 100), ("grid.ny", 100)]
    m = base_mission("thesis-sim06", big, prepare=case.prepare)
    assert m.grid.centre_latlon_deg == centre and m.data_path() == data
    assert [v.start_cell for v in m.vehicles] == [(97, 97), (50, 50)]
    # the first waypoints move with the launch cells; (98, 98) is outside the model: dropped
    assert [v.first_waypoint for v in m.vehicles] == [None, (51, 49)]
    plan = build_plan(["default", "lawnmower"], 6, tmp_path, fixed=big, prepare=case.prepare)
    from auvsampler.sweep.plan import grid_land

    land = grid_land(data, plan.runs[0].mission.grid)
    assert land[98, 98] and land[99, 97]
    for seed in range(6):
        pair = [s.mission for s in plan.runs if s.seed == seed]
        assert [v.start_cell for v in pair[0].vehicles] == [v.start_cell for v in pair[1].vehicles]
        assert not any(land[v.start_cell] for v in pair[0].vehicles)
    with pytest.raises(ConfigError, match="launch cell"):
        base_mission("default", prepare=FieldCase("one", data, None, ((3, 3),)).prepare)
    assert file_case("embedded").data_file == data
    with pytest.raises(ConfigError, match="no data file"):
        file_case(tmp_path / "missing.nc")


def test_suite_areas_run_through_the_suite_placement_with_launches_at_sea(
        scheduler, tmp_path, monkeypatch, capsys):
    from auvsampler import field_suite as fs
    from auvsampler.grid import MissionGrid
    from auvsampler.sweep.plan import grid_land
    from oceanserver import open_field

    cut = ROOT / "tests" / "data" / "norkyst_cut.nc"
    with open_field(cut) as f:  # an area whose south-east corner is on the cut's land
        lat, lon = (float(v) for v in f.grid_position_latlon_deg(17.0, 0.5))
    corner = MissionGrid(lat, lon, 50, 50, 200.0).east_north_m_to_latlon(-4900.0, 4900.0)
    area = fs.FieldArea("cut-corner", tuple(float(v) for v in corner), "test", 0, 0, 0, 0)
    monkeypatch.setattr(fs, "SUITE_AREAS", (area,))
    monkeypatch.setattr(fs, "norkyst_subset_path", lambda: cut)
    out, doc_path = tmp_path / "bench", tmp_path / "q.json"
    assert _bench().main(["--seeds", "2", "--hours", "0.1", "--out", str(out), "--json",
                          str(doc_path), "--scheduler", scheduler, "--no-progress"]) == 0
    doc = json.loads(doc_path.read_text(encoding="utf-8"))
    assert list(doc["fields"]) == ["cut-corner"]
    assert doc["fields"]["cut-corner"]["data_file"] == str(cut.resolve())
    assert doc["overall"]["ratio_final_vs_lawnmower"] is not None
    mission = base_mission("default", prepare=lambda m: fs.area_mission(m, area, data_path=cut))
    land = grid_land(cut, mission.grid)
    assert land.any()
    for method in doc["methods"]:
        for k in (0, 1):
            config = tomllib.loads((out / "cut-corner" / "runs" / method / f"seed-{k}" /
                                    "config.toml").read_text(encoding="utf-8"))
            assert not any(land[tuple(v["start_cell"])] for v in config["vehicles"])


FEATURE_RATIO_KEYS = ("ratio_front_vs_lawnmower", "ratio_front_position_vs_lawnmower",
                      "ratio_excursion_vs_lawnmower")


def test_forecast_error_truth_with_the_feature_ratios(scheduler, tmp_path, capsys):
    bench = _bench()
    out, doc_path = tmp_path / "bench", tmp_path / "q.json"
    args = ["--fields", "embedded", "--truth", "forecast-error", "--seeds", "2", "--hours",
            "0.2", "--out", str(out), "--json", str(doc_path), "--scheduler", scheduler,
            "--no-progress"]
    assert bench.main(args) == 0
    printed = capsys.readouterr().out
    doc = json.loads(doc_path.read_text(encoding="utf-8"))
    assert doc["truth"] == "forecast-error"
    entry = doc["fields"]["embedded"]
    for key in FEATURE_RATIO_KEYS:
        assert key in doc["overall"] and key in entry
        metric, base = bench.PLANE.ratios[key]
        mean, _ = _by_hand(out, "embedded", "default", base, metric)
        assert entry[key]["mean"] == pytest.approx(mean, rel=1e-12)
    summary = _summary(out, "embedded", "default", 0)
    truth = summary["truth"]
    # the forecast: every step but the last; the truth: the last step, its water moved
    assert truth["forecast_steps"] == ["2016-01-14T00:00:00Z", "2016-01-14T01:00:00Z"]
    assert truth["time"] == "2016-01-14T02:00:00Z"
    assert truth["displace_m"] == [1414.2, 1414.2]
    assert entry["prior"]["mae_prior"] == pytest.approx(summary["mae_prior"])
    assert entry["prior"]["mae_prior"] > 0.04  # the model-truth prior is 0.022 C off
    assert "the truth's features at the end" in printed and "front/lawn" in printed
    assert "prior against the truth" in printed
