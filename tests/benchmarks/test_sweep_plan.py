"""Sweep planning and aggregation, without running a mission."""

from __future__ import annotations

import json
import math
import pickle
import statistics
import tomllib
from pathlib import Path

import pytest

from auvsampler.mission.config import ConfigError, mission_to_toml
from auvsampler.sweep.aggregate import (
    aggregate_dir,
    collect_runs,
    format_table,
    t_interval,
    write_aggregate,
)
from auvsampler.sweep.plan import (
    DEFAULT_NOISE_SD_C,
    FINISHED,
    INCOMPLETE,
    MISSING,
    build_mission,
    build_plan,
    case_label,
    config_differences,
    jitter_start_cells,
    parse_scalar,
    parse_set,
    parse_vary,
    run_status,
)

# Student t quantiles t(0.975, df) from statistical tables.
T975 = {1: 12.706204736174698, 2: 4.302652729749464, 3: 3.182446305284263}


def test_values_parse_as_toml_scalars():
    assert parse_scalar("3") == 3 and isinstance(parse_scalar("3"), int)
    assert parse_scalar("0.25") == 0.25
    assert parse_scalar("true") is True
    assert parse_scalar("greedy") == "greedy"
    assert parse_scalar('"a b"') == "a b"
    assert parse_vary("planner.objective=variance_reduction,max_temperature") == (
        "planner.objective", ("variance_reduction", "max_temperature"))
    assert parse_vary('sensor.noise_sd_c=0, 0.01') == ("sensor.noise_sd_c", (0, 0.01))
    assert parse_vary('description="x,y",z') == ("description", ("x,y", "z"))
    assert parse_set("grid.nx=30") == ("grid.nx", 30)


@pytest.mark.parametrize("text", ["planner.objective", "=1,2", "k=", "k=1,1", 'k="open'])
def test_bad_vary_is_refused_with_a_message(text):
    with pytest.raises(ConfigError, match="vary|value|quote|KEY"):
        parse_vary(text)


def test_labels_name_the_scenario_and_the_varied_values():
    assert case_label("thesis-sim01", ()) == "thesis-sim01"
    assert case_label("default", [("planner.kappa", 2.0), ("gp.fit", True)]) == (
        "default__planner.kappa=2.0__gp.fit=true")
    assert "/" not in case_label("a/b", [("k", "x/y")])


def test_plan_is_scenarios_times_variations_times_seeds(tmp_path):
    plan = build_plan(["default", "no-comms"], 3, tmp_path,
                      vary=[parse_vary("planner.kappa=1.0,3.0")], hours=0.5)
    assert len(plan.cases) == 4 and len(plan.runs) == 12
    assert {r.seed for r in plan.runs} == {0, 1, 2}
    for spec in plan.runs:
        assert spec.mission.seed == spec.seed
        assert spec.mission.duration_h == 0.5
        assert spec.run_dir == tmp_path.resolve() / "runs" / spec.case / f"seed-{spec.seed}"
        kappa = dict(plan.cases[[c.label for c in plan.cases].index(spec.case)].settings)
        assert spec.mission.planner["kappa"] == kappa["planner.kappa"]
    # seed-major order: every case's seed 0 before any seed 1
    assert [r.seed for r in plan.runs[:4]] == [0, 0, 0, 0]


def test_noise_default_fills_in_only_where_the_scenario_has_none(tmp_path):
    noisy = tmp_path / "noisy.toml"
    noisy.write_text('name = "noisy"\n[sensor]\nnoise_sd_c = 0.02\n'
                     '[[vehicles]]\nname = "a"\nstart_cell = [0, 0]\n', encoding="utf-8")
    assert build_mission("default", 0).sensor.noise_sd_c == DEFAULT_NOISE_SD_C
    assert build_mission(str(noisy), 0).sensor.noise_sd_c == 0.02
    assert build_mission(str(noisy), 0, noise_sd_c=0.0).sensor.noise_sd_c == 0.0
    varied = build_mission("default", 0, [("sensor.noise_sd_c", 0.01)], noise_sd_c=0.0)
    assert varied.sensor.noise_sd_c == 0.01


def test_launch_jitter_is_seeded_bounded_and_shared_by_scenarios():
    base = build_mission("default", 4, start_jitter_cells=0)
    a = jitter_start_cells(base, 4, 3)
    assert a == jitter_start_cells(base, 4, 3)
    for v0, v1 in zip(base.vehicles, a.vehicles, strict=True):
        assert abs(v1.start_cell[0] - v0.start_cell[0]) <= 3
        assert abs(v1.start_cell[1] - v0.start_cell[1]) <= 3
        assert 0 <= v1.start_cell[0] < base.grid.nx and 0 <= v1.start_cell[1] < base.grid.ny
    other = jitter_start_cells(build_mission("no-comms", 4, start_jitter_cells=0), 4, 3)
    assert [v.start_cell for v in other.vehicles] == [v.start_cell for v in a.vehicles]
    seeds = {tuple(v.start_cell for v in jitter_start_cells(base, k, 3).vehicles)
             for k in range(8)}
    assert len(seeds) > 1
    assert jitter_start_cells(base, 4, 0) is base
    written = tomllib.loads(mission_to_toml(a))
    assert [tuple(v["start_cell"]) for v in written["vehicles"]] == [
        v.start_cell for v in a.vehicles]
    assert pickle.loads(pickle.dumps(a)) == a



def test_launch_jitter_stays_at_sea_and_refuses_a_launch_on_land():
    import numpy as np

    base = build_mission("default", 0, start_jitter_cells=0)
    sea = np.zeros((base.grid.nx, base.grid.ny), bool)
    for seed in range(6):  # no land near the launch cells: the same draw as without a mask
        assert jitter_start_cells(base, seed, 2, sea) == jitter_start_cells(base, seed, 2)
    land = sea.copy()
    land[:2, :] = True  # the two westernmost columns are land, except the launch cells
    for v in base.vehicles:
        land[v.start_cell] = False
    cells = {v.start_cell for seed in range(20)
             for v in jitter_start_cells(base, seed, 2, land).vehicles}
    assert all(not land[c] for c in cells)
    assert len(cells) > 2
    land[base.vehicles[1].start_cell] = True
    with pytest.raises(ConfigError, match="starts on land at cell"):
        jitter_start_cells(base, 0, 2, land)

def test_plan_refuses_bad_input_before_running(tmp_path):
    with pytest.raises(ConfigError, match="planner.objective"):
        build_plan(["default"], 2, tmp_path, vary=[("planner.objective", ("nonsense",))])
    with pytest.raises(ConfigError, match="no built-in scenario"):
        build_plan(["no-such-scenario"], 2, tmp_path)
    with pytest.raises(ConfigError, match="seeds"):
        build_plan(["default"], 0, tmp_path)
    with pytest.raises(ConfigError, match="both varied and set"):
        build_plan(["default"], 1, tmp_path, vary=[("grid.nx", (20, 30))],
                   fixed=[("grid.nx", 20)])
    with pytest.raises(ConfigError, match="share the folder"):
        build_plan(["default"], 1, tmp_path, vary=[("description", ("a/b", "a_b"))])


def test_run_status_and_changed_settings(tmp_path):
    mission = build_mission("default", 1)
    run = tmp_path / "seed-1"
    assert run_status(run) == MISSING
    run.mkdir()
    (run / "config.toml").write_text(mission_to_toml(mission), encoding="utf-8")
    assert run_status(run) == INCOMPLETE
    (run / "summary.json").write_text('{"mae_final": 0.0', encoding="utf-8")
    assert run_status(run) == INCOMPLETE
    (run / "summary.json").write_text('{"mae_final": 0.0}', encoding="utf-8")
    assert run_status(run) == FINISHED
    assert config_differences(run, mission) == []
    diffs = config_differences(run, mission.with_overrides(duration_h=2.0))
    assert diffs and diffs[0].startswith("duration_h")


def test_a_key_added_since_at_its_default_is_no_change(tmp_path):
    """A run folder written before a key existed (here the [metrics] table and the planner's
    yoyo_gain_factor) is the same run as one planned now with that key at its default."""
    mission = build_mission("default", 1)
    run = tmp_path / "seed-1"
    run.mkdir()
    doc = tomllib.loads(mission_to_toml(mission))
    del doc["metrics"]
    for vehicle in doc["vehicles"]:
        del vehicle["planner"]["yoyo_gain_factor"]
    from auvsampler.mission.toml_text import dumps

    (run / "config.toml").write_text(dumps(doc), encoding="utf-8")
    (run / "summary.json").write_text('{"mae_final": 0.0}', encoding="utf-8")
    assert config_differences(run, mission) == []
    diffs = config_differences(run, mission.with_setting("metrics.front_fraction", 0.2))
    assert diffs == ["metrics.front_fraction: 0.1 there, 0.2 now"]


def _fake_run(root: Path, case: str, seed: int, **summary: float) -> None:
    run = root / "runs" / case / f"seed-{seed}"
    run.mkdir(parents=True)
    (run / "summary.json").write_text(json.dumps({"scenario": case, "seed": seed,
                                                  "sim_seconds": 7200.0, **summary}))


def test_interval_is_student_t_over_seeds():
    iv = t_interval([1.0, 2.0, 3.0, 4.0])
    sd = statistics.stdev([1.0, 2.0, 3.0, 4.0])
    assert iv.n == 4 and iv.mean == 2.5 and iv.sd == pytest.approx(sd)
    assert iv.high - iv.mean == pytest.approx(T975[3] * sd / 2.0)
    single = t_interval([0.3, math.nan])
    assert single.n == 1 and single.mean == 0.3 and single.low is None


def test_aggregate_of_an_existing_folder_matches_hand_computation(tmp_path):
    maes = [0.012, 0.015, 0.011]
    for seed, mae in enumerate(maes):
        _fake_run(tmp_path, "alpha", seed, mae_final=mae, rmse_final=2 * mae,
                  mae_hotspot_final=mae / 2, cells_sampled=100 + seed, mae_time_mean=mae + 0.01,
                  distance_m=1000.0)
    _fake_run(tmp_path, "beta", 0, mae_final=0.02, rmse_final=0.03, mae_hotspot_final=0.01,
              cells_sampled=50, mae_time_mean=0.025, distance_m=500.0)
    (tmp_path / "runs" / "beta" / "seed-1").mkdir()  # an unfinished run
    (tmp_path / "runs" / "beta" / "notes").mkdir()  # not a seed folder: ignored
    records, unfinished = collect_runs(tmp_path)
    assert [(r.case, r.seed) for r in records] == [("alpha", 0), ("alpha", 1), ("alpha", 2),
                                                    ("beta", 0)]
    assert unfinished == [tmp_path / "runs" / "beta" / "seed-1"]
    table, _, _ = aggregate_dir(tmp_path)
    a = table["alpha"]
    mean, sd = statistics.mean(maes), statistics.stdev(maes)
    half = T975[2] * sd / math.sqrt(3)
    assert a["n"] == 3 and a["seeds"] == [0, 1, 2] and a["hours"] == pytest.approx(2.0)
    assert a["mae_final_mean"] == pytest.approx(mean)
    assert a["mae_final_ci95"] == pytest.approx([mean - half, mean + half])
    assert a["rmse_final_mean"] == pytest.approx(2 * mean)
    assert a["cells_sampled_mean"] == pytest.approx(101.0)
    assert a["cells_sampled_ci95"] == pytest.approx([101 - T975[2] / math.sqrt(3),
                                                     101 + T975[2] / math.sqrt(3)])
    assert a["mae_time_mean_mean"] == pytest.approx(mean + 0.01)
    assert table["beta"]["n"] == 1 and table["beta"]["mae_final_ci95"] == [None, None]
    path = write_aggregate(tmp_path, table)
    doc = json.loads(path.read_text())
    assert doc["cases"]["alpha"]["mae_final_ci95"] == pytest.approx(a["mae_final_ci95"])
    text = format_table(table)
    assert "alpha" in text and f"{mean:.5f} \N{PLUS-MINUS SIGN} {half:.5f}" in text
    only, _, _ = aggregate_dir(tmp_path, only=[("alpha", 0), ("alpha", 1)])
    assert list(only) == ["alpha"] and only["alpha"]["n"] == 2


def test_aggregate_of_a_folder_that_is_no_sweep(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a sweep folder"):
        collect_runs(tmp_path)


def test_the_table_prints_short_missions_in_hours_as_they_were_run():
    table = {"short": {"n": 2, "hours": 0.05}, "long": {"n": 2, "hours": 6.0},
             "half": {"n": 2, "hours": 2.5}}
    rows = {line.split()[0]: line.split()[2] for line in format_table(table).splitlines()[1:4]}
    assert rows == {"short": "0.05", "long": "6", "half": "2.5"}


def test_the_usage_shows_out_as_required_and_every_option():
    from auvsampler.cli import build_parser

    sweep = build_parser()._subparsers._group_actions[0].choices["sweep"]
    usage = sweep.format_usage()
    assert "--out DIR [" in usage and "[--out DIR]" not in usage
    assert "--aggregate-only DIR" in usage
    for action in sweep._actions:
        assert any(o in usage for o in action.option_strings or ["SCENARIO"]), action.dest


def test_thesis_with_names_says_what_it_adds(tmp_path, capsys):
    from auvsampler.cli import main

    corrupt = tmp_path / "corrupt.nc"
    corrupt.write_bytes(b"not netCDF")
    code = main(["sweep", "--thesis", "default", "thesis-sim05", "no-such-scenario",
                 "--out", str(tmp_path / "s"), "--data", str(corrupt)])
    err = capsys.readouterr().err
    assert code == 2
    note = next(line for line in err.splitlines() if line.startswith("note: --thesis"))
    assert "also no-such-scenario" in note
    assert "default, thesis-sim05 are already among them" in note


def test_the_figure_band_of_two_seeds_stays_at_or_above_zero(tmp_path):
    """With n = 2 the t band is wide (t = 12.7): below 0 it would show an impossible MAE."""
    import numpy as np

    from auvsampler.sweep.aggregate import RunRecord
    from auvsampler.sweep.figure import fig_mae_over_time

    records = []
    for seed, final in ((0, 0.010), (1, 0.002)):
        run = tmp_path / f"seed-{seed}"
        run.mkdir()
        (run / "metrics.csv").write_text(
            "time_s,model,mae_c,rmse_c,mae_hotspot_c,mean_sd_c,cells_sampled,distance_m\n"
            f"0,combined,0.02,0.03,0.02,0.03,0,0\n3600,combined,{final},0.02,0.01,0.02,9,900\n")
        records.append(RunRecord("small", seed, run, {}))
    ax = fig_mae_over_time(records).axes[0]
    (band,) = ax.collections
    lows = np.concatenate([p.vertices[:, 1] for p in band.get_paths()])
    assert lows.min() == 0.0  # clipped, not below: mean 0.006 - 12.7 * 0.0057 / 1.4 < 0
    (line,) = ax.get_lines()
    np.testing.assert_allclose(line.get_ydata(), [0.02, 0.006])
