"""Samples between depth layers filed under the nearest layer, shifted along the prior; samples
below the bottom of their layer dropped from the map."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from test_volume_mission import MISSION

from auvsampler.agent.core import DecisionCore
from auvsampler.agent.layer_filing import PriorShiftFiling
from auvsampler.gp.gridgp import GridGP
from auvsampler.gp.kernels import make_kernel
from auvsampler.grid import MissionGrid
from auvsampler.mission.assembly import build_core, open_mission
from auvsampler.mission.config_parse import mission_from_dict

DEPTHS_M = (0.5, 3.0, 8.0)
GRID = MissionGrid(63.47, 7.52, 6, 6, 200.0, depths_m=DEPTHS_M)
GRADIENT_C_PER_M = -0.2


def _prior() -> np.ndarray:
    """A prior cooling 0.2 C per metre down, a little warmer eastwards."""
    depth = np.asarray(DEPTHS_M)[:, None, None]
    east = np.arange(GRID.nx, dtype=float)[None, :, None] * 0.01
    return np.broadcast_to(10.0 + GRADIENT_C_PER_M * depth + east, GRID.volume_shape).copy()


def _core(grid: MissionGrid, filing: PriorShiftFiling | None) -> DecisionCore:
    gp = GridGP(grid, _prior(), make_kernel("matern32", 0.002, 4000.0), vertical_range_m=10.0)
    return DecisionCore(name="a", grid=grid, model=gp, planner=None, route=[(2, 1), (2, 5)],
                        depth_m=0.5, speed_m_s=1.6, noise_var_c2=1e-6, start_cell=(2, 0),
                        filing=filing)


def _at(grid: MissionGrid, cell: tuple[int, int], n: int) -> tuple[np.ndarray, np.ndarray]:
    lat, lon = grid.cell_centre_latlon(cell)
    return np.full(n, lat), np.full(n, lon)


def test_a_sample_between_layers_is_shifted_along_the_prior_to_its_layer() -> None:
    filing = PriorShiftFiling(DEPTHS_M, _prior())
    prior = _prior()
    ix, iy = np.array([2, 2, 4]), np.array([3, 3, 1])
    depth = np.array([2.0, 6.0, 8.0])  # layers 1 (3 m), 2 (8 m), 2 (8 m, on it)
    layers = np.array([1, 2, 2])
    residual_c = 0.05
    measured = 10.0 + GRADIENT_C_PER_M * depth + ix * 0.01 + residual_c
    filed = filing.values_at_layers(ix, iy, depth, layers, measured)
    assert filed == pytest.approx(prior[layers, ix, iy] + residual_c, abs=1e-12)


def test_samples_beyond_the_layers_or_over_a_missing_prior_are_filed_as_measured() -> None:
    prior = _prior()
    prior[2, 1, 1] = np.nan  # below the bottom there
    filing = PriorShiftFiling(DEPTHS_M, prior)
    filed = filing.values_at_layers(np.array([0, 1, 0]), np.array([0, 1, 0]),
                                    np.array([0.2, 6.0, 9.5]), np.array([0, 2, 2]),
                                    np.array([9.0, 8.0, 7.0]))
    assert filed.tolist() == [9.0, 8.0, 7.0]


def test_the_core_files_a_yoyo_s_samples_with_the_prior_s_change_in_depth() -> None:
    depth = np.linspace(1.8, 4.2, 12)  # all nearest the 3 m layer
    measured = 10.0 + GRADIENT_C_PER_M * depth + 0.01 * 2 + 0.03
    lat, lon = _at(GRID, (2, 3), depth.size)
    for filing, expected in ((PriorShiftFiling(DEPTHS_M, _prior()), _prior()[1, 2, 3] + 0.03),
                             (None, float(measured.mean()))):
        core = _core(GRID, filing)
        core.add_samples(np.arange(depth.size, dtype=float), lat, lon, measured,
                         layers=np.ones(depth.size, int), depths_m=depth)
        [closed] = core.close_cell()
        assert closed.layer == 1
        assert closed.observation.value_c == pytest.approx(expected, abs=1e-9)


def test_a_sample_below_the_bottom_of_its_layer_is_dropped_and_the_map_goes_on() -> None:
    layer_land = np.zeros(GRID.volume_shape, bool)
    layer_land[2, 2, :] = True  # the deepest layer is below the bottom along ix = 2
    grid = GRID.with_land(layer_land=layer_land)
    core = _core(grid, PriorShiftFiling(DEPTHS_M, _prior()))
    lat, lon = _at(grid, (2, 3), 4)
    closed = core.add_samples(np.arange(4.0), lat, lon, np.full(4, 8.4),
                              layers=np.array([1, 1, 2, 2]), depths_m=np.array([3, 4, 7, 8.0]))
    assert closed == []  # the cell's layer 1 stays open below the bottom of layer 2
    assert core.add_sample(5.0, lat[0], lon[0], 8.4, layer=2, depth_m=8.0) == []
    assert [(c.layer, c.n_samples) for c in core.close_cell()] == [(1, 2)]
    mean = core.model.mean_grid()
    assert np.isnan(mean[2, 2, 3]) and np.isfinite(mean[1, 2, 3])
    assert core.stats.samples == 5


def _mission(between_layers: str | None) -> dict:
    raw = tomllib.loads(MISSION)
    if between_layers is not None:
        raw["gp"]["between_layers"] = between_layers
    return raw


def test_the_mission_s_vehicles_file_by_its_gp_setting() -> None:
    for setting, shifted in ((None, True), ("prior-shift", True), ("nearest", False)):
        mission = mission_from_dict(_mission(setting))
        assert mission.gp.between_layers == (setting or "prior-shift")
        setup = open_mission(mission, 600.0)
        core = build_core(setup, setup.vehicles[0])
        cell = (3, 4)
        lat, lon = _at(setup.grid, cell, 3)
        core.add_samples(np.arange(3.0), lat, lon, np.full(3, 7.0), layers=np.ones(3, int),
                         depths_m=np.full(3, 2.0))
        [closed] = core.close_cell()
        prior = setup.fields.prior_c[:, cell[0], cell[1]]
        at_2_m = prior[0] + (2.0 - 0.5) / (3.0 - 0.5) * (prior[1] - prior[0])
        assert closed.observation.value_c == pytest.approx(
            7.0 + (prior[1] - at_2_m if shifted else 0.0), abs=1e-9)


def test_a_bad_between_layers_setting_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(MISSION.replace("vertical_range_m = 10.0\n",
                                    'vertical_range_m = 10.0\nbetween_layers = "closest"\n'))
    done = subprocess.run([sys.executable, "-m", "auvsampler", "sim", str(path), "--out",
                           str(tmp_path / "out"), "--no-progress"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert "gp.between_layers must be one of prior-shift, nearest, got 'closest'" in done.stderr


def test_a_band_files_only_the_samples_near_their_layer() -> None:
    prior = _prior()
    ix, iy = np.array([2, 2, 2, 2]), np.array([3, 3, 3, 3])
    depth = np.array([0.5, 0.9, 1.2, 7.6])  # layer 0 at 0.5 m: on it, 0.4 m off, 0.7 m off
    layers = np.array([0, 0, 0, 2])         # and layer 2 (8 m), 0.4 m above it
    measured = 10.0 + GRADIENT_C_PER_M * depth + ix * 0.01 + 0.05
    banded = PriorShiftFiling(DEPTHS_M, prior, band_m=0.5)
    filed = banded.values_at_layers(ix, iy, depth, layers, measured)
    everyone = PriorShiftFiling(DEPTHS_M, prior).values_at_layers(ix, iy, depth, layers,
                                                                  measured)
    np.testing.assert_array_equal(np.isnan(filed), [False, False, True, False])
    np.testing.assert_allclose(filed[[0, 1, 3]], everyone[[0, 1, 3]])
    as_measured = PriorShiftFiling(DEPTHS_M, prior, shift=False, band_m=0.5)
    kept = as_measured.values_at_layers(ix, iy, depth, layers, measured)
    np.testing.assert_array_equal(np.isnan(kept), [False, False, True, False])
    np.testing.assert_array_equal(kept[[0, 1, 3]], measured[[0, 1, 3]])
    with pytest.raises(ValueError, match="band_m must be > 0"):
        PriorShiftFiling(DEPTHS_M, prior, band_m=0.0)


def test_the_volume_scenario_files_within_its_band_and_maps_better_for_it(tmp_path) -> None:
    """The ``volume`` scenario (``layer_band_m = 0.5``) against the same mission filing every
    sample: over 2 h of the embedded field every layer is mapped better (0.0162 against
    0.0170 C over the volume at 3 h when this was written). Measured as the band was chosen:
    north-south lines, each observation where it was taken (with the lines and the shift to
    the cells' centres of the scenario now the band still maps the volume better, 0.02079
    against 0.02092 C, but three of its six layers within 0.5 % worse)."""
    from auvsampler.drive.simulated import Simulation
    from auvsampler.mission.scenarios import load_scenario

    banded = (load_scenario("volume").with_overrides(duration_h=2.0)
              .with_setting("planner.transect_axis", "ns")
              .with_setting("gp.shift_to_cell_centre", False))
    assert banded.gp.layer_band_m == 0.5
    every = dataclasses.replace(banded, gp=dataclasses.replace(banded.gp, layer_band_m=None))
    runs = {}
    for name, mission in (("banded", banded), ("every", every)):
        Simulation(mission, tmp_path / name).run()
        runs[name] = json.loads((tmp_path / name / "summary.json").read_text())
    assert runs["banded"]["mae_final"] < runs["every"]["mae_final"]
    assert all(b < e for b, e in zip(runs["banded"]["mae_final_layers"],
                                     runs["every"]["mae_final_layers"], strict=True))
