"""The simulator's combined map of a large area holds ``L^-1`` (no factor rows): the same map,
the same decisions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from auvsampler.drive.simulated import Simulation
from auvsampler.gp import model_factory
from auvsampler.mission.scenarios import load_scenario


def _run(out: Path) -> tuple[Simulation, list[dict]]:
    mission = load_scenario("fleet-of-four").with_overrides(duration_h=1.0)
    mission = mission.with_setting("gp.backend", "auto")
    sim = Simulation(mission, out)
    sim.run()
    decisions = [json.loads(line) for line in (out / "decisions.jsonl").read_text().splitlines()]
    for d in decisions:
        d.pop("planning_time_s", None)
    return sim, decisions


def test_combined_map_of_a_large_layer_is_the_same_map_in_less_memory(monkeypatch, tmp_path):
    small, small_decisions = _run(tmp_path / "small")  # 2 500 sea cells: a dense combined map
    # the same mission with the limit below its cells: the combined map is "large"
    monkeypatch.setattr(model_factory, "AUTO_DENSE_MAX_CELLS", 100)
    large, large_decisions = _run(tmp_path / "large")
    assert small.runner.combined.backend_requested == "auto"
    assert large.runner.combined.backend_requested == "inverse"
    for runner in large.runner.runners.values():  # the vehicles' maps are as they were
        assert runner.core.model.backend_requested == "auto"
    assert large.runner.combined.n_observations > 24  # past the first refit
    assert large_decisions == small_decisions and len(small_decisions) > 4
    np.testing.assert_allclose(large.runner.combined.mean_grid(),
                               small.runner.combined.mean_grid(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(large.runner.combined.sd_grid(), small.runner.combined.sd_grid(),
                               rtol=0, atol=1e-9)
    for a, b in zip(large.runner.metrics_rows, small.runner.metrics_rows, strict=True):
        assert a.keys() == b.keys()
        for key, value in a.items():
            if isinstance(value, float):
                assert value == pytest.approx(b[key], rel=1e-9, abs=1e-12), key
            else:
                assert value == b[key], key
