"""Both transports resolve a mission into the same per-vehicle decision cores."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from auvsampler.drive.simulated import Simulation
from auvsampler.mission.assembly import build_core, open_mission, stream_rng
from auvsampler.mission.scenarios import load_scenario, scenario_names


def _core_settings(core) -> dict:
    planner = core.planner
    model = core.model
    kernel = getattr(model, "kernel", None)
    return {
        "type": type(planner).__name__,
        "planner": dataclasses.asdict(planner.config) if planner is not None else None,
        "route": core.route,
        "budget_m": core.distance_budget_m,
        "start_cell": core.start_cell,
        "first_waypoint": core.first_waypoint,
        "speed_m_s": core.speed_m_s,
        "depth_m": core.depth_m,
        "model": type(model).__name__,
        "kernel": None if kernel is None or isinstance(kernel, str)
        else (type(kernel).__name__, kernel.variance_c2, kernel.range_m),
    }


@pytest.mark.parametrize("name", scenario_names())
def test_simulator_and_actor_build_the_same_cores(name: str) -> None:
    mission = load_scenario(name).with_overrides(duration_h=2.0)
    sim = Simulation(mission)
    # a learning GP's pre-mission estimate takes seconds: its scenarios compare the resolved
    # settings (the GP is built from the same GPConfig); the others build both paths' cores
    build = mission.gp.learning == "off"
    sim._assemble()
    for settings in sim.setup.vehicles:
        alone = open_mission(mission)  # as an actor opens it, for its one vehicle
        assert alone.mission.gp == sim.mission.gp
        assert alone.vehicle(settings.name) == settings
        runner = sim.runner.runners[settings.name]
        if build:
            assert _core_settings(build_core(alone, settings)) == _core_settings(runner.core)
        # the simulator draws a vehicle's noise and losses from the streams the actor uses
        draws = stream_rng(settings.sensor_seed).random(4)
        assert np.array_equal(runner.rng.random(4), draws)
        assert np.array_equal(runner.sharing.links.rng.random(4),
                              stream_rng(settings.link_seed).random(4))
    assert len({v.sensor_seed for v in sim.setup.vehicles}) == len(sim.setup.vehicles)


def test_start_time_delays_the_start_and_shortens_the_budget() -> None:
    mission = load_scenario("thesis-sim06").with_overrides(duration_h=1.0)
    v0 = dataclasses.replace(mission.vehicles[0], start_time_s=1200.0)
    mission = dataclasses.replace(mission, vehicles=[v0, *mission.vehicles[1:]])
    settings = open_mission(mission).vehicle(v0.name)
    assert settings.start_time_s == 1200.0
    assert settings.budget_m == pytest.approx(v0.speed_m_s * 2400.0)
    result = Simulation(mission).run()
    late = result.summary["per_vehicle"][v0.name]
    other = result.summary["per_vehicle"][mission.vehicles[1].name]
    assert late["samples"] < other["samples"]
    assert late["distance_m"] <= v0.speed_m_s * 2400.0 + 1.0


def test_a_learning_gp_is_estimated_before_the_mission_once_per_mission(monkeypatch) -> None:
    import auvsampler.gp.model_factory as factory

    fits = []
    estimate = factory.premission_hyperparameters
    monkeypatch.setattr(factory, "premission_hyperparameters",
                        lambda *a, **k: fits.append(1) or estimate(*a, **k))
    setup = open_mission(load_scenario("no-comms").with_overrides(duration_h=1.0))
    cores = [build_core(setup, v) for v in setup.vehicles]
    combined = setup.model_builder()()
    assert len(fits) == 1
    assert cores[0].model is not cores[1].model is not combined
    assert cores[0].model.start_parameters == cores[1].model.start_parameters
