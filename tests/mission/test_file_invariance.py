"""What must not depend on how an ocean is written: units, layout, a constant offset.

The embedded ocean is written as float32 files: SINMOD in degrees C (the reference), SINMOD in
K, CF z-level, and with 1 C added to every step; every shipped scenario is run (an hour of it)
on the reference and on a CF file in K with the offset (all three changes at once), the default
on each change alone: the final maps agree to the files' rounding (less the offset) and the
vehicles decide the same; quality control fails none of the reference's samples. And a file
whose steps differ by a constant (the model's spread the same everywhere) gives the same map
with and without ``amplitude = "model-spread"``, in C as in K.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ocean_variants import constant_step_ocean, embedded_ocean, write_cf, write_sinmod

from auvsampler.drive.simulated import Simulation
from auvsampler.gp.amplitude import spread_covariate
from auvsampler.mission.scenarios import load_scenario, scenario_names

HOURS = 1.0
OFFSET_C = 1.0
# float32 files: C values near 8 round to 5e-7, K values near 281 to 3e-5
ROUND_OFF_C = 2e-4


@pytest.fixture(scope="module")
def ocean_files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("oceans")
    ocean = embedded_ocean()
    steps = constant_step_ocean()
    return {
        "sinmod-c": write_sinmod(ocean, folder / "sinmod-c.nc"),
        "sinmod-k": write_sinmod(ocean, folder / "sinmod-k.nc", "K"),
        "cf-c": write_cf(ocean, folder / "cf-c.nc"),
        "sinmod-c-offset": write_sinmod(ocean, folder / "sinmod-offset.nc", offset_c=OFFSET_C),
        "cf-k-offset": write_cf(ocean, folder / "cf-k-offset.nc", "K", offset_c=OFFSET_C),
        "steps-c": write_sinmod(steps, folder / "steps-c.nc"),
        "steps-k": write_sinmod(steps, folder / "steps-k.nc", "K"),
    }


def _run(scenario: str, path: Path, out: Path, hours: float = HOURS, **gp: Any
         ) -> tuple[np.ndarray, list[tuple]]:
    """The final combined map and every decision (where to, why) of ``scenario`` on ``path``."""
    mission = load_scenario(scenario)
    mission = dataclasses.replace(
        mission, duration_h=min(hours, mission.duration_h),
        data=dataclasses.replace(mission.data, file=str(path)),
        gp=dataclasses.replace(mission.gp, **gp))
    sim = Simulation(mission, out)
    sim.run()
    lines = (out / "decisions.jsonl").read_text().splitlines()
    decisions = [(d["vehicle"], d["iteration"], d["time_s"], d["cell"], d["waypoint"],
                  d["target"], d["stop_reason"], d.get("depth_m"), d.get("yoyo_m"))
                 for d in map(json.loads, lines)]
    return sim.runner.combined.mean_grid(), decisions


def _same(scenario: str, variants: tuple[str, ...], files: dict[str, Path], out: Path) -> None:
    base_map, base_decisions = _run(scenario, files["sinmod-c"], out / "c")
    sea = np.isfinite(base_map)
    assert sea.any() and len(base_decisions) >= 2
    # quality control fails no clean sample (it would change what the map is given)
    flags = [line.rsplit(",", 1)[1] for line in
             (out / "c" / "samples.csv").read_text().splitlines()[1:]]
    assert flags and "4" not in flags and "9" not in flags
    for variant in variants:
        shift = OFFSET_C if variant.endswith("offset") else 0.0
        other_map, decisions = _run(scenario, files[variant], out / variant)
        assert decisions == base_decisions, variant
        np.testing.assert_array_equal(np.isfinite(other_map), sea)
        np.testing.assert_allclose(other_map[sea] - shift, base_map[sea], rtol=0,
                                   atol=ROUND_OFF_C, err_msg=variant)


@pytest.mark.parametrize("scenario", scenario_names())
def test_every_scenario_maps_a_kelvin_cf_file_with_an_offset_alike(scenario: str, ocean_files,
                                                                   tmp_path) -> None:
    _same(scenario, ("cf-k-offset",), ocean_files, tmp_path)


def test_units_layout_and_offset_each_change_nothing(ocean_files, tmp_path) -> None:
    _same("default", ("sinmod-k", "cf-c", "sinmod-c-offset"), ocean_files, tmp_path)


def test_a_uniform_spread_gives_no_amplitude(ocean_files, tmp_path) -> None:
    maps = {}
    for units in ("c", "k"):
        for amplitude in ("model-spread", "none"):
            maps[units, amplitude], _ = _run("default", ocean_files[f"steps-{units}"],
                                             tmp_path / f"{units}-{amplitude}", hours=3.0,
                                             amplitude=amplitude)
    sea = np.isfinite(maps["c", "none"])
    for units in ("c", "k"):   # the spread says nothing: the stationary model's map
        np.testing.assert_allclose(maps[units, "model-spread"][sea], maps[units, "none"][sea],
                                   rtol=0, atol=1e-6, err_msg=units)
    # K rounds the 0.03 C steps to 3e-5, which the fitted noise sees (before the mend the
    # amplitude made the C and K maps differ by 0.022 C). The truth is the prior plus a uniform
    # 0.03 C, which the map carries from the measured cells as far as the fitted range (and,
    # outside the area measured, as far as the share of variance removed, which the range
    # sets too): the rounding moves that range, and the maps differ by up to 0.0055 C where it
    # ends, on 6 of the 2 500 cells.
    np.testing.assert_allclose(maps["k", "none"][sea], maps["c", "none"][sea], rtol=0,
                               atol=7e-3)


def test_a_spread_that_varies_by_rounding_only_is_near_zero() -> None:
    rng = np.random.default_rng(3)
    base = rng.normal(8.0, 0.2, (40, 40))
    steps = np.stack([base + 0.03 * k for k in range(3)])
    steps = steps + rng.normal(0.0, 1e-6, steps.shape)        # rounding noise
    z = spread_covariate(steps, np.zeros((40, 40), bool))
    assert z is not None and np.abs(z).max() < 1e-2
    # a spread that really varies keeps its standardisation: sd 1 over the sea
    varied = np.stack([base + 0.03 * k * np.linspace(0.5, 2.0, 40)[:, None] for k in range(3)])
    zv = spread_covariate(varied, np.zeros((40, 40), bool))
    assert zv is not None and abs(zv.std() - 1.0) < 1e-9
