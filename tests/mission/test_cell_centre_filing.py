"""Cell observations moved to their cell's centre along the gradient their vehicle measured
(``[gp] shift_to_cell_centre``)."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from test_volume_mission import MISSION

from auvsampler.agent.along_track import MAX_GAP_S, AlongTrackShift
from auvsampler.agent.core import DecisionCore
from auvsampler.gp.gridgp import GridGP
from auvsampler.gp.kernels import make_kernel
from auvsampler.grid import MissionGrid
from auvsampler.mission.assembly import build_core, open_mission
from auvsampler.mission.config_parse import mission_from_dict

GRID = MissionGrid(63.47, 7.52, 40, 6, 200.0)
FRONT_C_PER_CELL = 0.06  # 0.3 C per km along ix


def test_an_observation_moves_to_its_centre_along_the_gradient_since_the_layer_s_last() -> None:
    shift = AlongTrackShift()
    assert shift.value_at_centre((5, 3), 0, 5.2, 3.5, 8.00, 0.0) == 8.00  # nothing before
    # 0.06 C over one cell along ix; the centre of (6, 3) lies 0.3 cells further on
    assert shift.value_at_centre((6, 3), 0, 6.2, 3.5, 8.06, 120.0) == pytest.approx(8.078)
    # the next, moving on diagonally: the gradient along the track, the centre's offset
    # projected on it (0.5 cells across the track do not count)
    moved = shift.value_at_centre((7, 4), 0, 7.2, 4.5 - 0.5, 8.10, 240.0)
    along = np.array([1.0, 0.5]) / np.hypot(1.0, 0.5)
    offset = np.array([7.5 - 7.2, 4.5 - 4.0])
    assert moved == pytest.approx(8.10 + 0.04 / np.hypot(1.0, 0.5) * (offset @ along))


def test_no_move_from_a_last_observation_too_near_too_far_too_old_or_of_another_layer() -> None:
    shift = AlongTrackShift()
    shift.value_at_centre((5, 3), 0, 5.2, 3.5, 8.0, 0.0)
    assert shift.value_at_centre((5, 3), 1, 5.9, 3.5, 9.0, 10.0) == 9.0  # layer 1's first
    assert shift.value_at_centre((5, 3), 0, 5.4, 3.5, 8.1, 20.0) == 8.1  # 0.2 cells: noise
    assert shift.value_at_centre((8, 3), 0, 8.2, 3.5, 8.2, 60.0) == 8.2  # 2.8 cells: a gap
    assert shift.value_at_centre((9, 3), 0, 9.2, 3.5, 8.3, 60.0 + MAX_GAP_S + 1) == 8.3  # old
    assert shift.value_at_centre((10, 3), 0, 10.2, 3.5, 8.4, 800.0) != 8.4  # then on again


def _prior() -> np.ndarray:
    return 8.0 + FRONT_C_PER_CELL * np.indices(GRID.shape, dtype=float)[0]


def _core(shift: bool) -> DecisionCore:
    gp = GridGP(GRID, _prior(), make_kernel("matern32", 0.01, 3000.0))
    return DecisionCore(name="a", grid=GRID, model=gp, planner=None, route=[(2, 1), (2, 5)],
                        depth_m=0.5, speed_m_s=1.6, noise_var_c2=1e-6, start_cell=(0, 3),
                        shift_to_cell_centre=shift)


def test_a_yoyo_s_crossings_across_a_front_map_the_centres_better_moved() -> None:
    """A line along ix through the centres of row 3 whose layer is crossed once every 1.3
    cells (a yo-yo's band), each crossing a sample anywhere along the line in its cell: as
    measured each carries the front's change over its distance from the centre (up to 0.03 C
    here); moved along the measured gradient, the line's cells are within the sensor's noise
    (MAE 0.7e-3 against 15.1e-3 C at the crossed centres when this was written)."""
    rng = np.random.default_rng(5)
    truth = _prior() + 0.3 + 0.1 * np.sin(np.arange(GRID.nx) / 5.0)[:, None]
    along_ix = np.arange(0.4, GRID.nx - 0.2, 1.3)  # the crossings, in cell units along ix

    def truth_at(x: np.ndarray) -> np.ndarray:  # between centres, as the ocean server
        return np.interp(x, np.arange(GRID.nx) + 0.5, truth[:, 3])

    errors = {}
    for shift in (False, True):
        core = _core(shift)
        east, north = GRID.cell_east_north_m(along_ix - 0.5, np.full(along_ix.size, 3.0))
        lat, lon = GRID.east_north_m_to_latlon(east, north)
        values = truth_at(along_ix) + rng.normal(0.0, 0.0005, along_ix.size)
        core.add_samples(60.0 * np.arange(along_ix.size), lat, lon, values)
        core.close_cell()
        crossed = sorted({int(x) for x in along_ix})
        mean = core.model.mean_grid()
        errors[shift] = float(np.mean(np.abs(mean[crossed, 3] - truth[crossed, 3])))
    assert errors[True] < 0.2 * errors[False]


def _mission(shift: bool | None, layers: bool) -> dict:
    raw = tomllib.loads(MISSION)
    if not layers:
        del raw["grid"]["depths_m"]
        del raw["gp"]["vertical_range_m"]
    if shift is not None:
        raw["gp"]["shift_to_cell_centre"] = shift
    return raw


@pytest.mark.parametrize("layers", [False, True])
def test_the_mission_s_vehicles_move_observations_to_centres_by_its_gp_setting(
        layers: bool) -> None:
    for shift in (None, False, True):
        mission = mission_from_dict(_mission(shift, layers))
        assert mission.gp.shift_to_cell_centre is bool(shift)
        setup = open_mission(mission, 600.0)
        core = build_core(setup, setup.vehicles[0])
        grid = setup.grid
        filed = []
        for k, cell in enumerate(((3, 4), (4, 4))):
            east, north = grid.cell_east_north_m(cell[0] + 0.2, cell[1])  # 0.2 cells on
            lat, lon = grid.east_north_m_to_latlon(east, north)
            core.add_samples(np.array([30.0 * k]), np.array([lat]), np.array([lon]),
                             np.array([7.0 + 0.1 * k]), depths_m=np.array([grid.depths_m[0]]))
            filed += [c.observation.value_c for c in core.close_cell()]
        # 0.1 C over one cell, the second's centre 0.2 cells behind where it was measured
        assert filed == pytest.approx([7.0, 7.1 - (0.02 if shift else 0.0)], abs=1e-9)
