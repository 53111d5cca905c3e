"""A mission over several depth layers: depth plans, samples at their own depth, per-layer
metrics, the shipped ``volume`` scenario and config errors."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import imcpy
import numpy as np
import pytest
from test_actor_e2e import Sims, assert_no_plan_trouble, start_actors

from auvsampler import default_data_file
from auvsampler.actor.settings import log_file
from auvsampler.agent.core import DecisionCore
from auvsampler.depth_profile import DepthPlan
from auvsampler.drive.replay import logged_decisions, replay_decisions
from auvsampler.drive.simulated import run_mission
from auvsampler.gp.gridgp import GridGP
from auvsampler.gp.kernels import make_kernel
from auvsampler.grid import MissionGrid
from auvsampler.imc.lsf import read_lsf
from auvsampler.mission.assembly import build_core, open_mission
from auvsampler.mission.config_parse import load_mission, mission_from_dict
from auvsampler.mission.scenarios import load_scenario, scenario_names
from auvsampler.model import Observation
from auvsampler.planner import PlannerConfig, PlannerState, build_planner
from auvsampler.planner.depth import DepthChooser, column_max, column_mean
from auvsampler.planner.objectives import (
    MeanObjective,
    SdReductionObjective,
    VarianceReductionObjective,
)
from auvsampler.runs.actor_log import read_log
from auvsampler.runs.reader import RunFolder
from auvsampler.runs.resume import resume_state
from oceanserver.server import ServerThread
from oceanserver.sinmod import SinmodField

MISSION = """
name = "small-volume"
duration_h = 1.2
[grid]
nx = 12
ny = 12
cell_size_m = 200.0
depths_m = [0.5, 3.0, 8.0]
[truth]
time = "last"
[gp]
kernel = "matern32"
variance_c2 = 0.002
range_m = 4000.0
noise_var_c2 = 1e-6
vertical_range_m = 10.0
[planner]
planner = "greedy"
objective = "variance_reduction"
[communication]
mode = "perfect"
[[vehicles]]
name = "lauv-simulator-1"
start_cell = [0, 0]
speed_m_s = 1.6
depth_m = 0.5
"""
GRID = MissionGrid(63.47, 7.52, 8, 8, 200.0, depths_m=(0.5, 3.0, 8.0))
NOISE = 1e-6


def _mission(**planner: object):
    raw = tomllib.loads(MISSION)
    raw["planner"].update(planner)
    return mission_from_dict(raw)


def _run(tmp_path: Path, name: str, **planner: object) -> RunFolder:
    run_mission(_mission(**planner), tmp_path / name)
    return RunFolder.load(tmp_path / name)


def _decisions(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "decisions.jsonl").read_text().splitlines()]


def test_a_small_volume_mission_samples_several_layers_and_reports_each(tmp_path):
    run = _run(tmp_path, "adaptive")
    layers = set(run.samples["layer"].tolist())
    assert len(layers) > 1 and layers <= {0, 1, 2}
    assert len(set(run.cells["layer"].tolist())) > 1
    # each sample row carries its own depth, of its own layer
    depth = np.asarray(run.samples["depth_m"], float)
    nearest = np.abs(depth[:, None] - np.array(GRID.depths_m)[None, :]).argmin(axis=1)
    assert (nearest == np.asarray(run.samples["layer"], int)).all()
    assert depth.max() > 3.0
    final = run.metrics_for("combined")
    for k in range(3):
        assert np.isfinite(final[f"mae_c_layer{k}"]).all()
    assert final["mae_c"][-1] < final["mae_c"][0]
    plans = [d for d in _decisions(tmp_path / "adaptive") if d.get("waypoint")]
    assert plans and all("depth_m" in d for d in plans)
    assert all(any(n.startswith("depth: ") for n in d["notes"]) for d in plans)


def test_depth_layer_holds_the_vehicle_depth(tmp_path):
    run = _run(tmp_path, "layer", depth="layer")
    assert set(run.samples["depth_m"].tolist()) == {0.5}
    assert set(run.samples["layer"].tolist()) == {0}
    assert not any("depth_m" in d for d in _decisions(tmp_path / "layer"))


def test_depth_yoyo_flies_every_leg_as_a_yoyo(tmp_path):
    run = _run(tmp_path, "yoyo", depth="yoyo")
    plans = [d for d in _decisions(tmp_path / "yoyo") if d.get("waypoint")]
    assert plans and all(d["yoyo_m"] == [0.5, 8.0] for d in plans)
    assert set(run.samples["layer"].tolist()) == {0, 1, 2}
    # the track holds the depth of each fix, up and down the yo-yo
    track_depth = np.asarray(run.tracks["depth_m"], float)
    assert track_depth.min() < 1.0 and track_depth.max() > 7.5


def _gp(layer_sampled: int | None) -> GridGP:
    gp = GridGP(GRID, 7.0, make_kernel("matern32", 0.002, 3000.0), vertical_range_m=6.0)
    if layer_sampled is not None:
        gp.assimilate([Observation((ix, iy), 7.0, NOISE, f"d/{ix}/{iy}", 0.0, "d",
                                   layer_sampled)
                       for ix in range(GRID.nx) for iy in range(GRID.ny)])
    return gp


@pytest.mark.parametrize("dense", [0, 2])
def test_a_densely_sampled_layer_is_not_chosen_over_an_unsampled_one(dense):
    # a factor that makes the yo-yo earn its place: the choice is between the held layers
    chooser = DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0,
                           yoyo_gain_factor=3.0)
    start_depth = GRID.depths_m[dense]  # the tie-break would keep the vehicle there
    plan = chooser.choose(_gp(dense), np.zeros(GRID.shape, bool), (0, 0), (0, 4), start_depth)
    assert plan.plan.yoyo_m is None and plan.plan.depth_m != GRID.depths_m[dense]
    # by default the plan that scores best: the yo-yo, which passes the unsampled layers too
    default = DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0)
    assert default.choose(_gp(dense), np.zeros(GRID.shape, bool), (0, 0), (0, 4),
                          start_depth).plan.yoyo_m == (0.5, 8.0)
    plans = chooser.plans((0, 0), (0, 4), start_depth)
    assert [p.plan.yoyo_m is None for p in plans] == [True, True, True, False]
    assert plans[0].plan.depth_m == start_depth  # first in the tie-break: where the vehicle is


def test_the_yoyo_is_flown_when_it_scores_the_factor_over_the_best_layer():
    gp = _gp(None)
    eager = DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0,
                         yoyo_gain_factor=1.0)
    plan = eager.choose(gp, np.zeros(GRID.shape, bool), (0, 0), (0, 4), 0.5)
    assert plan.plan.yoyo_m == (0.5, 8.0) and set(plan.layers) == {0, 1, 2}
    reluctant = DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0,
                             yoyo_gain_factor=100.0)
    assert reluctant.choose(gp, np.zeros(GRID.shape, bool), (0, 0), (0, 4),
                            0.5).plan.yoyo_m is None


@pytest.mark.parametrize("objective", [VarianceReductionObjective(NOISE),
                                       SdReductionObjective(NOISE)])
@pytest.mark.parametrize("sampled", [None, 1])
def test_a_yoyo_over_every_held_layer_s_cells_is_taken_unscored_as_scoring_takes_it(
        objective, sampled, monkeypatch):
    gp = _gp(sampled)
    chooser = DepthChooser(GRID, objective, "adaptive", 15.0)
    visited = np.zeros(GRID.shape, bool)
    plans = chooser.plans((0, 0), (0, 4), 0.5)
    assert chooser.yoyo_covers_holds(plans)
    # every hold's gain is at most the yo-yo's ...
    gains = chooser._gains(gp, visited, plans)
    assert all(g <= gains[-1] for g in gains[:-1])
    # ... so the full scoring takes the yo-yo too; the chooser takes it without scoring
    with monkeypatch.context() as m:
        m.setattr(chooser, "yoyo_covers_holds", lambda plans: False)
        scored = chooser.choose(gp, visited, (0, 0), (0, 4), 0.5)
    monkeypatch.setattr(type(gp), "path_variance_reductions", _no_scoring)
    monkeypatch.setattr(type(gp), "path_sd_reductions", _no_scoring)
    gp.assimilate([Observation((5, 5), 7.1, NOISE, "new", 0.0, "d", 2)])
    unscored = chooser.choose(gp, visited, (0, 0), (0, 4), 0.5)
    assert unscored.plan == scored.plan and unscored.label == scored.label
    # the map was read as scoring reads it: what it held is folded into its posterior then
    assert gp._n_pending == 0


def _no_scoring(*args: object) -> list[float]:
    raise AssertionError("the plans were scored")


def test_the_yoyo_is_scored_unless_it_covers_every_hold_under_a_factor_of_one(
        monkeypatch):
    covering = DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0)
    plans = covering.plans((0, 0), (0, 4), 0.5)
    assert covering.yoyo_covers_holds(plans)
    reluctant = DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0,
                             yoyo_gain_factor=1.5)
    assert not reluctant.yoyo_covers_holds(plans)  # a factor above 1 needs the scores
    mean = DepthChooser(GRID, MeanObjective(), "adaptive", 15.0)
    assert not mean.yoyo_covers_holds(plans)  # only reductions are monotone in the cells
    # short cells under deep layers: the yo-yo passes each layer in a few cells only
    deep = MissionGrid(63.47, 7.52, 8, 8, 100.0, depths_m=(0.5, 10.0, 30.0))
    chooser = DepthChooser(deep, VarianceReductionObjective(NOISE), "adaptive", 15.0)
    assert not chooser.yoyo_covers_holds(chooser.plans((0, 0), (0, 4), 0.5))
    gp = GridGP(deep, 7.0, make_kernel("matern32", 0.002, 3000.0), vertical_range_m=20.0)
    monkeypatch.setattr(type(gp), "path_variance_reductions", _no_scoring)
    with pytest.raises(AssertionError, match="the plans were scored"):
        chooser.choose(gp, np.zeros(deep.shape, bool), (0, 0), (0, 4), 0.5)


def test_a_yoyo_dwell_at_the_surface_still_passes_every_layer_of_a_200_m_cell():
    # six layers to 17.5 m: a yo-yo cycle is 131 m, so a 60 m dwell still fits in a cell
    grid = MissionGrid(63.47, 7.52, 8, 8, 200.0, depths_m=(0.5, 2.5, 4.5, 8.75, 12.5, 17.5))
    chooser = DepthChooser(grid, VarianceReductionObjective(NOISE), "adaptive", 15.0,
                           yoyo_dwell_m=60.0)
    plans = chooser.plans((0, 0), (0, 6), 0.5)
    yoyo = plans[-1]
    assert yoyo.plan.yoyo_m == (0.5, 17.5) and yoyo.plan.dwell_m == 60.0
    assert all(p.plan.dwell_m == 0.0 for p in plans[:-1])  # a held layer has none
    cells = set(zip(yoyo.cells, yoyo.layers, strict=True))
    # every layer of every cell the leg crosses whole (it starts and ends at cell centres)
    assert {((0, iy), k) for iy in range(1, 6) for k in range(6)} <= cells
    gp = GridGP(grid, 7.0, make_kernel("matern32", 0.002, 3000.0), vertical_range_m=6.0)
    chosen = chooser.choose(gp, np.zeros(grid.shape, bool), (0, 0), (0, 6), 0.5)
    assert chosen.plan == yoyo.plan
    with pytest.raises(ValueError, match="yoyo_dwell_m"):
        DepthChooser(grid, VarianceReductionObjective(NOISE), "adaptive", 15.0,
                     yoyo_dwell_m=-5.0)


@pytest.mark.parametrize(("vertical_range_m", "deep_turn_m"), [(1.0, 8.0), (400.0, 3.0)])
def test_the_yoyo_span_follows_the_learned_vertical_range(vertical_range_m, deep_turn_m):
    # layers that vary apart need the full yo-yo; a column one layer explains needs less of it
    gp = GridGP(GRID, 7.0, make_kernel("matern32", 0.002, 3000.0),
                vertical_range_m=vertical_range_m)
    chooser = DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0,
                           yoyo_span_tolerance=0.05)
    plans = chooser.plans((0, 0), (0, 4), 0.5)
    assert [p.plan.yoyo_m for p in plans if p.plan.yoyo_m] == [(0.5, 3.0), (0.5, 8.0)]
    assert not chooser.yoyo_covers_holds(plans)  # the spans are told apart by their scores
    chosen = chooser.choose(gp, np.zeros(GRID.shape, bool), (0, 0), (0, 4), 0.5)
    assert chosen.plan.yoyo_m == (0.5, deep_turn_m)
    # without a tolerance the full span, whatever the range
    full = DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0)
    assert full.choose(gp, np.zeros(GRID.shape, bool), (0, 0), (0, 4),
                       0.5).plan.yoyo_m == (0.5, 8.0)


@pytest.mark.parametrize(("vertical_range_m", "held"), [(1.0, False), (400.0, True)])
def test_the_surface_is_held_where_the_learned_model_says_it_explains_the_column(
        vertical_range_m, held):
    gp = GridGP(GRID, 7.0, make_kernel("matern32", 0.002, 3000.0),
                vertical_range_m=vertical_range_m)
    visited = np.zeros(GRID.shape, bool)
    chooser = DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0,
                           surface_hold_share=0.8)
    plans = chooser.plans((0, 0), (0, 4), 8.0)  # from the deepest layer: the surface is not
    assert not chooser.yoyo_covers_holds(plans)  # where the vehicle is, and it is scored
    chosen = chooser.choose(gp, visited, (0, 0), (0, 4), 8.0)
    if held:
        assert chosen.plan.yoyo_m is None and chosen.plan.depth_m == 0.5
    else:
        assert chosen.plan.yoyo_m == (0.5, 8.0)
    # off by default: the yo-yo, whatever the range
    default = DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0)
    assert default.choose(gp, visited, (0, 0), (0, 4), 8.0).plan.yoyo_m == (0.5, 8.0)
    with pytest.raises(ValueError, match="surface_hold_share"):
        DepthChooser(GRID, VarianceReductionObjective(NOISE), "adaptive", 15.0,
                     surface_hold_share=1.5)


def test_a_leg_over_shallow_water_keeps_above_the_bottom():
    layer_land = np.zeros(GRID.volume_shape, bool)
    layer_land[2, 0, :] = True  # the deepest layer is below the bottom along column ix = 0
    grid = GRID.with_land(layer_land=layer_land)
    chooser = DepthChooser(grid, VarianceReductionObjective(NOISE), "yoyo", 15.0)
    (plan,) = chooser.plans((0, 0), (0, 4), 0.5)
    assert plan.plan.yoyo_m == (0.5, 3.0) and 2 not in plan.layers


def test_the_greedy_planner_gives_its_leg_a_depth_plan():
    planner = build_planner(PlannerConfig(planner="greedy", objective="variance_reduction",
                                          noise_var_c2=NOISE), GRID, 0, 1)
    state = PlannerState(cell=(0, 0), model=_gp(0), visited=np.zeros(GRID.shape, bool),
                         iteration=0, depth_m=0.5)
    decision = planner.decide(state)
    plan = decision.depth_plan
    assert decision.waypoint is not None and plan is not None and plan.yoyo_m == (0.5, 8.0)
    core = DecisionCore(name="v", grid=GRID, model=_gp(0), planner=planner, depth_m=0.5,
                        speed_m_s=1.6, noise_var_c2=NOISE, start_cell=(0, 0))
    wp = core.start(0.0)
    assert wp is not None and (wp.depth_plan.depth_m, wp.depth_plan.yoyo_m) == (plan.depth_m,
                                                                      plan.yoyo_m)
    holding = build_planner(PlannerConfig(planner="greedy", objective="variance_reduction",
                                          noise_var_c2=NOISE, yoyo_gain_factor=3.0), GRID, 0, 1)
    held = holding.decide(state).depth_plan
    assert held is not None
    assert held.yoyo_m is None and held.depth_m in GRID.depths_m[1:]  # not the sampled layer
    core = DecisionCore(name="v", grid=GRID, model=_gp(0), planner=holding, depth_m=0.5,
                        speed_m_s=1.6, noise_var_c2=NOISE, start_cell=(0, 0))
    wp = core.start(0.0)
    assert wp is not None and wp.depth_plan.depth_m == held.depth_m
    assert wp.depth_plan.yoyo_m is None


def test_one_layer_planners_are_unchanged():
    one = MissionGrid(63.47, 7.52, 8, 8, 200.0)
    planner = build_planner(PlannerConfig(planner="greedy"), one, 0, 1)
    assert type(planner).__name__ == "GreedyPlanner"
    assert column_max(np.ones((3, 3))).shape == (3, 3)
    vol = np.array([[[1.0, np.nan]], [[3.0, np.nan]]])
    assert column_max(vol).tolist()[0][0] == 3.0 and np.isnan(column_max(vol)[0, 1])
    assert column_mean(vol)[0, 0] == 2.0 and np.isnan(column_mean(vol)[0, 1])


def test_the_volume_scenario_is_shipped():
    assert "volume" in scenario_names()
    mission = load_scenario("volume")
    assert len(mission.grid.depths_m) == 6 and len(mission.vehicles) == 2
    assert mission.planner_config(mission.vehicles[0]).depth == "adaptive"
    assert mission.gp.learning == "online" and mission.duration_h == 13.0


def _sim_error(tmp_path: Path, text: str) -> str:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    done = subprocess.run([sys.executable, "-m", "auvsampler", "sim", str(path), "--out",
                           str(tmp_path / "out"), "--no-progress"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and not (tmp_path / "out").exists()
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    return lines[0]


@pytest.mark.parametrize(("old", "new", "message"), [
    ('planner = "greedy"', 'planner = "greedy"\ndepth = "deep"',
     "planner.depth must be one of adaptive, yoyo, layer, got 'deep'"),
    ('planner = "greedy"', 'planner = "greedy"\nyoyo_gain_factor = 0',
     "planner.yoyo_gain_factor must be > 0"),
    ('planner = "greedy"', 'planner = "greedy"\nyoyo_dwell_m = -10',
     "planner.yoyo_dwell_m must be >= 0"),
    ('planner = "greedy"', 'planner = "greedy"\nyoyo_span_tolerance = 1',
     "planner.yoyo_span_tolerance must be <= 0.99"),
    ('planner = "greedy"', 'planner = "greedy"\nsurface_hold_share = 2',
     "planner.surface_hold_share must be <= 1"),
    ('planner = "greedy"', 'planner = "lookahead"',
     "planner.planner = 'lookahead' plans one depth layer; a grid of 3 layers needs"),
    ("vertical_range_m = 10.0\n", "",
     "gp.vertical_range_m is needed on a grid of 3 depth layers"),
])
def test_config_errors_are_one_line(tmp_path, old, new, message):
    assert message in _sim_error(tmp_path, MISSION.replace(old, new, 1))


def test_a_learning_gp_maps_the_volume_and_learns_its_vertical_range(tmp_path):
    raw = tomllib.loads(MISSION)
    raw["gp"] = {"kernel": "matern32", "learning": "online", "noise_var_c2": 1e-6}
    raw["duration_h"] = 0.6
    result = run_mission(mission_from_dict(raw), tmp_path / "learn")
    gp = result.summary["gp"]
    assert gp["premission"]["vertical_range_m"] > 0
    run = RunFolder.load(tmp_path / "learn")
    assert len(set(run.cells["layer"].tolist())) > 1


ACTOR_MISSION = """
name = "volume-loopback"
duration_h = 1.0
[grid]
nx = 12
ny = 12
cell_size_m = 100.0
depths_m = [0.5, 3.0, 8.0]
[gp]
kernel = "matern32"
variance_c2 = 0.002
range_m = 3000.0
noise_var_c2 = 1e-6
vertical_range_m = 10.0
shift_to_cell_centre = true
[planner]
planner = "greedy"
objective = "variance_reduction"
[output]
metrics_interval_s = 120.0
snapshot_interval_s = 300.0
[[vehicles]]
name = "lauv-simulator-1"
start_cell = [0, 0]
planner = { depth = "yoyo" }
[[vehicles]]
name = "lauv-simulator-2"
start_cell = [0, 11]
"""


@pytest.fixture
def ocean():
    srv = ServerThread(SinmodField.open(default_data_file()), port=0)
    srv.start()
    yield srv
    srv.stop()


def test_actors_beside_vehicle_sims_fly_depth_plans(tmp_path, ocean):
    path = tmp_path / "mission.toml"
    path.write_text(ACTOR_MISSION)
    mission = load_mission(path)
    names = [v.name for v in mission.vehicles]
    fleet = Sims(names, speed_factor=100.0)
    try:
        out = tmp_path / "runs"
        actors = start_actors(mission, names, out, fleet, ocean.address[1],
                              duration_s=0.25 * 3600)
        summaries = {n: a.join() for n, a in actors.items()}
    finally:
        fleet.close()
    for name, at in actors.items():
        assert at.error is None, at.error
        pv = summaries[name]["per_vehicle"][name]
        assert pv["waypoints_reached"] >= 4 and pv["observations"] >= 10, pv
        assert_no_plan_trouble(out, name)
        log = read_log(log_file(out / name, name))
        samples = [r for r in log if r["k"] == "sample"]
        assert len({r["layer"] for r in samples}) > 1  # each sample at its own depth
        assert max(r["depth_m"] for r in samples) > 2.0
        decisions = [r["record"] for r in log if r["k"] == "decision"
                     and r["record"].get("waypoint")]
        assert decisions and all("depth_m" in d for d in decisions)
        # the logged inputs, fed to a core built as the fast simulator builds it, give the
        # same decisions, depth plans included
        logged = logged_decisions(log_file(out / name, name))
        assert replay_decisions(mission, log_file(out / name, name), name) == logged
        run = RunFolder.load(out / name)
        assert len(set(run.cells["layer"].tolist())) > 1
        assert "mae_c_layer2" in run.metrics_for(name).columns
        lsf = list(read_lsf(out / name / f"imc-{name}" / "Data.lsf.gz"))
        zs = {round(m.z.value, 1) for m in lsf if isinstance(m, imcpy.Reference)}
        assert len(zs) > 1, zs  # References at more than one depth
    first_log = read_log(log_file(out / names[0], names[0]))
    yoyo = [r["record"] for r in first_log if r["k"] == "decision" and r["record"].get("waypoint")]
    assert all(d["yoyo_m"] == [0.5, 8.0] for d in yoyo)
    # each waypoint set is logged with its depth plan, so a resumed actor flies it on
    sets = [r for r in first_log if r["k"] == "waypoint" and r["event"] == "set"]
    assert sets and all(r["yoyo_m"] == [0.5, 8.0] and 0.5 <= r["end_depth_m"] <= 8.0
                        for r in sets), sets


def test_a_resumed_vehicle_flies_its_pending_leg_s_depth_plan():
    records = [
        {"k": "mission", "vehicle": "v", "mission_start_posix_s": 0.0, "duration_s": 600.0},
        {"k": "waypoint", "t": 1.0, "event": "set", "cell": [0, 4], "depth_m": 0.5,
         "yoyo_m": [0.5, 8.0], "end_depth_m": 8.0},
        {"k": "waypoint", "t": 90.0, "event": "reached", "cell": [0, 4]},
        {"k": "waypoint", "t": 91.0, "event": "set", "cell": [5, 4], "depth_m": 3.0,
         "yoyo_m": None, "end_depth_m": 3.0},
    ]
    state = resume_state(records, "v")
    assert state.pending_waypoint == (5, 4)
    assert state.pending_depth_plan == DepthPlan(3.0, None, 3.0)
    state = resume_state(records[:2], "v")
    assert state.pending_depth_plan == DepthPlan(0.5, (0.5, 8.0), 8.0)
    assert resume_state(records[:3], "v").pending_depth_plan is None
    setup = open_mission(mission_from_dict(tomllib.loads(MISSION)), 600.0)
    core = build_core(setup, setup.vehicles[0], start_cell=(0, 0), first_waypoint=(0, 4),
                      first_depth_plan=state.pending_depth_plan)
    wp = core.start(100.0)
    assert (wp.cell, wp.depth_plan) == ((0, 4), DepthPlan(0.5, (0.5, 8.0), 8.0))
    assert core.leg_depth_plan == DepthPlan(0.5, (0.5, 8.0), 8.0)
    # the next leg is planned from the depth the yo-yo ends at
    asked: list[float | None] = []
    decide = core.planner.decide
    core.planner.decide = lambda state: asked.append(state.depth_m) or decide(state)
    core.plan_ahead(100.0)
    assert asked == [8.0] and core.waypoint_reached(200.0) is not None
