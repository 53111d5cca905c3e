"""PlannerConfig: the [planner] table of a mission file."""

import tomllib

import pytest
from planner_support import small_grid

from auvsampler.planner import PlannerConfig, build_planner

SIM6_VEHICLE2 = """
[planner]
planner = "greedy"
objective = "max_temperature"
uncertainty_cap_sd_c = 0.09
peer_exclusion = "quadrant"
peer_exclusion_from_iteration = 2
opening_cell = [9, 0]
opening_iterations = 50
mix = { variance_reduction = 1.0, max_abs_gradient = 0.5 }
"""


def test_toml_table_round_trips():
    table = tomllib.loads(SIM6_VEHICLE2)["planner"]
    cfg = PlannerConfig.from_dict(table)
    assert cfg.planner == "greedy"
    assert cfg.uncertainty_cap_sd_c == 0.09
    assert cfg.opening_cell == (9, 0)
    assert cfg.mix == {"variance_reduction": 1.0, "max_abs_gradient": 0.5}
    assert PlannerConfig.from_dict(cfg.to_dict()) == cfg


def test_defaults_build_a_planner():
    cfg = PlannerConfig.from_dict({})
    assert cfg.planner == "lookahead" and cfg.objective == "variance_reduction"
    build_planner(cfg, small_grid(), 0, 2)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"objective": "maxx"}, "planner.objective must be one of"),
        ({"planner": "random"}, "planner.planner must be one of"),
        ({"partition": "thirds"}, "planner.partition must be one of"),
        ({"uncertainty_cap": 0.1}, "unknown key planner.uncertainty_cap"),
        ({"uncertainty_cap_sd_c": -0.1}, "planner.uncertainty_cap_sd_c must be >= 0"),
        ({"uncertainty_cap_sd_c": "0.1"}, "planner.uncertainty_cap_sd_c must be a number"),
        ({"noise_var_c2": 0.0}, "planner.noise_var_c2 must be > 0"),
        ({"step_cells": 1.5}, "planner.step_cells must be a whole number"),
        ({"beam_width": 0}, "planner.beam_width must be >= 1"),
        ({"exclude_visited": 1}, "planner.exclude_visited must be true or false"),
        ({"opening_cell": [1, 2, 3]}, "planner.opening_cell must be a cell [ix, iy]"),
        ({"objective": "mix"}, "needs planner.mix"),
        ({"mix": {"warmth": 1.0}}, "planner.mix key must be one of"),
        ({"mix": {"ucb": -1.0}}, "planner.mix.ucb must be >= 0"),
        ({"time_budget_s": float("inf")}, "planner.time_budget_s must be a finite number"),
    ],
)
def test_bad_values_name_the_key(table, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        PlannerConfig.from_dict(table)


def test_later_tables_override_earlier_ones():
    base = {"objective": "max_temperature", "uncertainty_cap_sd_c": 0.09}
    cfg = PlannerConfig.from_tables(base, {"objective": "min_temperature"}, None)
    assert cfg.objective == "min_temperature"
    assert cfg.uncertainty_cap_sd_c == 0.09


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"opening_cell": [10, 0]}, "outside the 10 x 8 grid"),
        ({"partition": "halves_ns", "region_part": "west"}, "must be one of south, north"),
        ({"partition": "quadrants", "region_part": 4}, "must be in 0..3"),
        ({"region_part": "north"}, "needs a fixed partition"),
    ],
)
def test_grid_dependent_checks_happen_at_build(table, message):
    cfg = PlannerConfig.from_dict(table)
    with pytest.raises(ValueError, match=message):
        build_planner(cfg, small_grid(), 0, 2)


def test_opening_cell_on_land_is_refused():
    import numpy as np

    land = np.zeros((10, 8), bool)
    land[9, 7] = True
    with pytest.raises(ValueError, match="on land"):
        build_planner(PlannerConfig(opening_cell=(9, 7)), small_grid(land=land), 0, 1)


def test_vehicle_index_is_checked():
    with pytest.raises(ValueError, match="vehicle_index"):
        build_planner(PlannerConfig(), small_grid(), 2, 2)
