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


def test_the_defaults_path_follows_the_water(tmp_path):
    """A front displaced east in one truth and west in the other: the default's paths differ
    (under 60 % of the sampled cells in common) and each truth is mapped better by its own
    path than by the other's flown over it.

    When this was written the default's two paths shared 39 % of their cells, and each truth
    was mapped to 13.6 against 18.1 (moved east) and 15.8 against 18.9 (moved west) 1e-3 C by
    its own path against the other's. The default before its gated pulls (the even sweep of
    the test below) failed this test: 346 cells in common of 346."""
    doc = _counterfactual().measure("default", 6.0, 1500.0, tmp_path)
    assert doc["fraction_in_common"] < 0.6
    assert doc["own_path_maps_better"]


def test_the_even_sweep_flies_the_same_path_over_both_truths(tmp_path):
    """The default with its pulls off (lines evenly spaced from the forecast and the budget):
    the same cells over both truths, so neither path maps its own truth better. This is what
    the counterfactual tells apart from a path that follows the water."""
    text = scenario_path("default").read_text(encoding="utf-8")
    assert 'pull_gate = "surprise"' in text
    mission = tmp_path / "even.toml"
    mission.write_text(text.replace("residual_weight = 3.0", "residual_weight = 0.0", 1)
                       .replace("hotspot_weight = 3.0", "hotspot_weight = 0.0", 1)
                       .replace('pull_gate = "surprise"', 'pull_gate = "none"', 1),
                       encoding="utf-8")
    doc = _counterfactual().measure(str(mission), 6.0, 1500.0, tmp_path / "runs")
    assert doc["fraction_in_common"] > 0.95
    assert not doc["own_path_maps_better"]
