"""The quality benchmark over a volume (``--3d``): area layers, the plan, paired ratios."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from quality_fields import FieldCase, file_case
from quality_layers import (
    N_LAYERS,
    _spread,
    area_layer_depths_m,
    layered_area,
    with_layers,
)
from quality_paired import (
    LAYER_LAWNMOWER,
    VOLUME_GOAL,
    VOLUME_RATIOS,
    YOYO_LAWNMOWER,
    area_report,
    overall,
)
from test_quality_bench import _bench

from auvsampler.mission.config import ConfigError
from auvsampler.mission.mission_fields import mission_grid
from auvsampler.mission.scenarios import load_scenario
from auvsampler.sweep.aggregate import RunRecord
from oceanserver import open_field

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[2]
CUT = ROOT / "tests" / "data" / "norkyst_cut.nc"
METHODS = ["volume", YOYO_LAWNMOWER, LAYER_LAWNMOWER]


def test_spread_takes_levels_by_index_or_splits_the_widest_gaps():
    assert _spread([0.0, 3.0, 10.0, 15.0, 25.0, 50.0, 75.0], 6) == [0, 3, 10, 25, 50, 75]
    assert _spread([0.0, 3.0, 10.0, 15.0, 25.0], 6) == [0, 3, 10, 15, 20, 25]
    assert _spread([0.0, 10.0, 50.0], 6) == [0, 10, 20, 30, 40, 50]


def test_area_layers_are_file_levels_or_between_two_with_sea_under_all_the_surface_sea():
    mission = FieldCase("cut", CUT).prepare(load_scenario("volume"))
    with open_field(CUT) as field:
        depths = area_layer_depths_m(field, mission)
        levels = list(field.layer_centres_m)
        grid = mission_grid(field, 50, 50, 200.0, None, depths[0], depths_m=depths)
    assert len(depths) == N_LAYERS and list(depths) == sorted(depths)
    assert depths[0] == levels[0] and depths[-1] in levels
    assert np.all(grid.layer_ocean[-1] | ~grid.layer_ocean[0])
    with open_field(CUT) as field, pytest.raises(ConfigError, match="no volume"):
        area_layer_depths_m(field, mission, max_depth_m=5.0)


def test_with_layers_sets_the_grid_and_the_vehicles_depth():
    m = with_layers(load_scenario("volume-yoyo-lawnmower"), [0.0, 5.0, 10.0])
    assert m.grid.depths_m == (0.0, 5.0, 10.0) and m.grid.depth_m == 0.0
    assert [(v.depth_m, v.lawnmower_depth) for v in m.vehicles] == [(0.0, "yoyo")] * 2


def test_plan_of_3d_runs_names_the_three_methods_per_area_with_its_layers(tmp_path):
    bench = _bench()
    scenario = load_scenario("volume")
    cases = bench.layered_cases([file_case("embedded"), FieldCase("cut", CUT)], scenario)
    assert cases[0].depths_m == scenario.grid.depths_m
    assert cases[1].depths_m == layered_area("cut", FieldCase("cut", CUT).prepare,
                                             scenario).depths_m
    args = bench._parser().parse_args(["--3d", "--seeds", "2", "--hours", "1", "--json", "x"])
    args.out, args.fixed = tmp_path, []
    plans = bench._plans(cases, list(bench.VOLUME.methods), args)
    for case, plan in plans:
        assert [c.label for c in plan.cases] == METHODS
        assert len(plan.runs) == 6
        for run in plan.runs:
            assert run.mission.grid.depths_m == case.depths_m
            assert {v.depth_m for v in run.mission.vehicles} == {case.depths_m[0]}
        depth_plans = {r.case: {v.lawnmower_depth for v in r.mission.vehicles if v.preplanned}
                       for r in plan.runs}
        assert depth_plans == {"volume": set(), YOYO_LAWNMOWER: {"yoyo"},
                               LAYER_LAWNMOWER: {"layer"}}


def _records(values: dict[str, list[float]]) -> list[RunRecord]:
    return [RunRecord(case, seed, Path("."), {"mae_final": v, "mae_time_mean": 2 * v,
                                              "mae_hotspot_final": 3 * v, "distance_m": 1e3})
            for case, vs in values.items() for seed, v in enumerate(vs)]


def test_volume_ratios_pair_against_both_lawnmowers_and_name_the_worst_area():
    a = area_report(_records({"volume": [1.0, 2.0], YOYO_LAWNMOWER: [2.0, 2.0],
                              LAYER_LAWNMOWER: [4.0, 4.0]}), METHODS, "volume", VOLUME_RATIOS)
    b = area_report(_records({"volume": [3.0, 3.0], YOYO_LAWNMOWER: [2.0, 2.0],
                              LAYER_LAWNMOWER: [3.0, 3.0]}), METHODS, "volume", VOLUME_RATIOS)
    assert set(VOLUME_RATIOS) <= set(a)
    assert a["ratio_final_vs_yoyo_lawnmower"]["mean"] == pytest.approx(0.75)
    assert a["ratio_hotspot_vs_layer_lawnmower"]["mean"] == pytest.approx(0.375)
    doc = overall({"a": a, "b": b}, METHODS, "volume", VOLUME_RATIOS, VOLUME_GOAL)
    assert doc["ratio_final_vs_yoyo_lawnmower"] == pytest.approx((0.75 + 1.5) / 2)
    assert doc["worst_ratio_final_vs_yoyo_lawnmower"] == pytest.approx(1.5)
    assert doc["worst_field"] == "b"
    with pytest.raises(ValueError, match="goal"):
        overall({"a": a}, METHODS, "volume", VOLUME_RATIOS, "ratio_final_vs_lawnmower")


def test_a_tiny_3d_run_gives_every_ratio_and_the_layers(scheduler, tmp_path, capsys):
    out, doc_path = tmp_path / "bench", tmp_path / "q.json"
    assert _bench().main(["--3d", "--fields", "embedded", "--seeds", "2", "--hours", "0.1",
                          "--set", "grid.nx=16", "--set", "gp.learning=off", "--set",
                          "gp.vertical_range_m=5.0", "--out", str(out),
                          "--json", str(doc_path), "--scheduler", scheduler,
                          "--no-progress"]) == 0
    printed = capsys.readouterr().out
    doc = json.loads(doc_path.read_text(encoding="utf-8"))
    assert doc["volume"] is True and doc["methods"] == METHODS
    entry = doc["fields"]["embedded"]
    depths = list(load_scenario("volume").grid.depths_m)
    assert entry["depths_m"] == depths
    for key in VOLUME_RATIOS:
        assert entry[key]["n"] == 2 and len(entry[key]["ci95"]) == 2
        assert doc["overall"][key] is not None
    assert doc["overall"]["worst_field"] == "embedded"
    assert set(entry["distance_m"]) == set(METHODS)
    assert all(len(entry["methods"][m]["mae_final_layers_mean"]) == len(depths)
               for m in METHODS)
    # the two lawnmowers fly the same route
    assert entry["distance_m"][YOYO_LAWNMOWER] == pytest.approx(
        entry["distance_m"][LAYER_LAWNMOWER])
    config = tomllib.loads((out / "embedded" / "runs" / YOYO_LAWNMOWER / "seed-1" /
                            "config.toml").read_text(encoding="utf-8"))
    assert config["grid"]["depths_m"] == depths and config["grid"]["nx"] == 16
    assert doc["set"] == {"grid.nx": 16, "gp.learning": "off", "gp.vertical_range_m": 5.0}
    assert "final/yoyo" in printed and "hotspot/layer" in printed
    assert "layers of embedded: 0.5, 2.5, 4.5, 8.75, 12.5, 17.5 m; final MAE per layer" in printed


def test_areas_picks_areas_by_name_and_refuses_an_unknown_one(tmp_path, capsys):
    import contextlib

    bench = _bench()
    with contextlib.ExitStack() as stack:
        picked = bench.field_cases(["embedded", str(CUT)], stack, ["norkyst_cut"])
    assert [c.name for c in picked] == ["norkyst_cut"]
    assert bench.main(["--3d", "--fields", "embedded", "--areas", "nowhere", "--json",
                       str(tmp_path / "q.json"), "--out", str(tmp_path / "o")]) == 2
    assert "no area 'nowhere' among embedded" in capsys.readouterr().err
