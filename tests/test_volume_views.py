"""3-D baselines and views: the one-depth and yo-yo lawnmowers at equal distance, the figures of
a volume run folder (layers, sections, profiles) and its per-layer numbers in report and compare."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from auvsampler.agent.core import STOP_ROUTE_DONE, DecisionCore
from auvsampler.gp import ExponentialKernel, GridGP
from auvsampler.grid import MissionGrid
from auvsampler.mission.assembly import resolve_vehicles
from auvsampler.mission.config import ConfigError, mission_to_toml
from auvsampler.mission.config_parse import mission_from_dict
from auvsampler.mission.lawnmower import lawnmower_yoyo_m, route_length_m

DEPTHS_M = (0.5, 2.0, 5.0, 10.0, 15.0, 20.0)
VOLUME_GRID = MissionGrid(63.47, 7.52, 20, 16, 200.0, depths_m=DEPTHS_M)
HOURS = 2.0


def _lawnmowers(**grid: object) -> dict:
    return {
        "name": "volume-lawnmowers", "duration_h": HOURS, "grid": {"nx": 20, "ny": 16, **grid},
        "vehicles": [
            {"name": "flat", "start_cell": [0, 0], "preplanned": "lawnmower", "depth_m": 2.0},
            {"name": "yoyo", "start_cell": [0, 15], "preplanned": "lawnmower",
             "lawnmower_depth": "yoyo"},
        ],
    }


def _waypoints(settings, grid: MissionGrid) -> list:
    """Every waypoint a decision core gives for the vehicle's route, in order."""
    prior = np.full(grid.volume_shape, 7.0)
    model = GridGP(grid, prior, ExponentialKernel(0.01, 2000.0), vertical_range_m=10.0)
    core = DecisionCore(name=settings.name, grid=grid, model=model, planner=None,
                        depth_m=settings.depth_m, speed_m_s=settings.speed_m_s,
                        noise_var_c2=1e-6, start_cell=settings.start_cell, route=settings.route,
                        route_yoyo_m=settings.route_yoyo_m)
    out = [core.start(0.0)]
    while (wp := core.waypoint_reached(float(len(out)))) is not None:
        out.append(wp)
    assert core.stop_reason == STOP_ROUTE_DONE
    return out


def test_yoyo_lawnmower_flies_the_same_route_over_the_layers() -> None:
    mission = mission_from_dict(_lawnmowers(depths_m=list(DEPTHS_M)))
    assert [v.lawnmower_depth for v in mission.vehicles] == ["layer", "yoyo"]
    flat, yoyo = resolve_vehicles(mission, VOLUME_GRID, HOURS * 3600.0)
    assert flat.route_yoyo_m is None and yoyo.route_yoyo_m == (0.5, 20.0)
    flat_wps, yoyo_wps = _waypoints(flat, VOLUME_GRID), _waypoints(yoyo, VOLUME_GRID)
    assert all(w.yoyo_m is None and w.depth_m == 2.0 for w in flat_wps)
    assert all(w.yoyo_m == (0.5, 20.0) for w in yoyo_wps)
    assert [w.cell for w in yoyo_wps] == list(yoyo.route)
    # the same pattern on each half, at equal distance: the yo-yo changes depth only
    assert flat.budget_m == yoyo.budget_m
    size = VOLUME_GRID.cell_size_m
    flat_m = route_length_m(flat.start_cell, [w.cell for w in flat_wps], size)
    yoyo_m = route_length_m(yoyo.start_cell, [w.cell for w in yoyo_wps], size)
    assert flat_m == pytest.approx(yoyo_m) and 0.9 * flat.budget_m < flat_m <= flat.budget_m
    assert [c[0] for c in flat.route] == [c[0] for c in yoyo.route]


def test_yoyo_plan_of_the_layers() -> None:
    assert lawnmower_yoyo_m(DEPTHS_M, "yoyo") == (0.5, 20.0)
    assert lawnmower_yoyo_m(DEPTHS_M, "layer") is None
    with pytest.raises(ValueError, match="layer, yoyo"):
        lawnmower_yoyo_m(DEPTHS_M, "deep")


def test_lawnmower_depth_config_is_checked_and_round_trips() -> None:
    mission = mission_from_dict(_lawnmowers(depths_m=list(DEPTHS_M)))
    again = mission_from_dict(tomllib.loads(mission_to_toml(mission)))
    assert [v.lawnmower_depth for v in again.vehicles] == ["layer", "yoyo"]
    one_layer = _lawnmowers()
    one_layer["vehicles"][1]["lawnmower_depth"] = "layer"
    text = mission_to_toml(mission_from_dict(one_layer))
    assert "lawnmower_depth" not in text  # the default is not written: config.toml as before
    bad = [
        (_lawnmowers(), "needs a grid of several depth layers"),
        (_lawnmowers(depths_m=[0.5, 5.0]), "must be one of layer, yoyo"),
        (_lawnmowers(depths_m=[0.5, 5.0]), "applies to preplanned"),
    ]
    bad[1][0]["vehicles"][1]["lawnmower_depth"] = "zigzag"
    del bad[2][0]["vehicles"][1]["preplanned"]
    for raw, words in bad:
        with pytest.raises(ConfigError, match=words):
            mission_from_dict(raw)
