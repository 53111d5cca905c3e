"""One forecast, two truths: does the default's path follow the water it measures?
(``benchmarks/counterfactual.py``)."""

from __future__ import annotations

import pytest
from test_quality_bench import benchmark_script

from auvsampler.mission.scenarios import load_scenario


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
    doc = _counterfactual().measure("default", 3.0, 1500.0, tmp_path)
    assert doc["fraction_in_common"] < 0.6
    assert doc["own_path_maps_better"]
