"""One forecast, two truths: does the default's path follow the water it measures?
(``benchmarks/counterfactual.py``)."""

from __future__ import annotations

import pytest
from test_quality_bench import benchmark_script

from auvsampler.mission.scenarios import load_scenario, scenario_path


def _counterfactual():
    return benchmark_script("counterfactual")


def test_a_run_flown_again_as_a_route_is_the_same_run(tmp_path):
    """The replay the counterfactual rests on: a run's own waypoints, flown as a pre-planned
    route over its own truth, give its map again."""
    cf = _counterfactual()
    mission = cf.truths(load_scenario("default").with_overrides(duration_h=2.0),
                        1500.0)["east"]
    run = cf.fly(mission, tmp_path / "own")
    again = cf.fly(mission, tmp_path / "again", cf.waypoints(run))
    assert cf.sampled_cells(again) == cf.sampled_cells(run)
    # the same cells and observations; the maps agree to the refits' optimiser tolerance
    assert again.summary["mae_final"] == pytest.approx(run.summary["mae_final"], rel=1e-4)


@pytest.mark.xfail(strict=True, reason=(
    "the default's path is planned from the forecast and the budget alone: over the embedded "
    "field's water moved 1.5 km east or west (6 h) it samples the same 346 cells (100 % in "
    "common) and each path maps the other truth exactly as well as its own"))
def test_the_defaults_path_follows_the_water(tmp_path):
    """A front displaced east in one truth and west in the other: the default's paths differ
    (under 60 % of the sampled cells in common) and each truth is mapped better by its own
    path than by the other's flown over it."""
    doc = _counterfactual().measure("default", 6.0, 1500.0, tmp_path)
    assert doc["fraction_in_common"] < 0.6
    assert doc["own_path_maps_better"]


def test_a_sweep_weighted_by_the_measured_residual_follows_the_water(tmp_path):
    """The same two truths, the default with ``residual_weight = 3``: its lines go where the
    measurements say the forecast was wrong, so the two paths share under 60 % of their cells
    (44 % when this was written) and each truth is mapped better by its own path."""
    text = scenario_path("default").read_text(encoding="utf-8")
    assert "residual_weight" not in text
    mission = tmp_path / "residual.toml"
    mission.write_text(text.replace("[planner]\n", "[planner]\nresidual_weight = 3.0\n", 1),
                       encoding="utf-8")
    doc = _counterfactual().measure(str(mission), 6.0, 1500.0, tmp_path / "runs")
    assert doc["fraction_in_common"] < 0.6
    assert doc["own_path_maps_better"]
