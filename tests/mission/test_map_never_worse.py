"""The map is never worse than the forecast it started from.

The field made to provoke it: the embedded ocean's forecast (its 00 and 01 UTC steps), and a
truth (its 02 UTC step) that is 0.2 C warmer than the forecast on the west side, where both
vehicles launch, and 0.2 C colder on the east side. The first cells measured all say "warmer";
a map that moves the whole area by their mean residual is 1.8x worse than the forecast in the
east half an hour in (it did, when the learned mean offset was added to the prior). The GP
carries the measured water only as far as its range.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from ocean_variants import embedded_ocean, write_sinmod

from auvsampler.drive.simulated import Simulation
from auvsampler.mission.scenarios import load_scenario
from auvsampler.runs.reader import RunFolder

RAMP_C = 0.2
HALF_WIDTH_M = 5000.0  # the default grid's half width


def west_warm_east_cold(path: Path) -> Path:
    """The embedded ocean with its last step warmer by ``RAMP_C`` in the west, colder in the
    east, linearly across the default grid's width (east of the file's centre)."""
    ocean = embedded_ocean()
    lat0, lon0 = float(np.nanmean(ocean.lats)), float(np.nanmean(ocean.lons))
    east_m = (ocean.lons - lon0) * math.cos(math.radians(lat0)) * 111_320.0
    ramp = RAMP_C * np.clip(-east_m / HALF_WIDTH_M, -1.0, 1.0)
    ocean.temperature_c[-1] = ocean.temperature_c[-1] + ramp[None, :, :]
    return write_sinmod(ocean, path)


@pytest.mark.parametrize("scenario", ["default", "lawnmower"])
def test_no_metrics_row_is_above_the_priors_mae(scenario: str, tmp_path: Path) -> None:
    mission = load_scenario(scenario).with_overrides(duration_h=1.0)
    mission = dataclasses.replace(
        mission, data=dataclasses.replace(mission.data, file=str(west_warm_east_cold(
            tmp_path / "ramp.nc")), prior_until="2016-01-14T01:00:00Z"))
    Simulation(mission, tmp_path / "run").run()
    run = RunFolder.load(tmp_path / "run")
    prior = run.summary["mae_prior"]
    rows = run.metrics_for("combined")
    mae = np.asarray(rows["mae_c"], float)
    assert len(mae) >= 6 and rows["cells_sampled"][-1] >= 2 * 24  # past two refits
    assert mae.max() <= prior * (1.0 + 1e-9), np.round(mae / prior, 3).tolist()
    assert mae[-1] < 0.9 * prior  # and the measurements did improve it
