"""One forecast, two truths in 3-D: does the volume mission's depth plan follow the water?

The forecast is the embedded ocean's 00 and 01 UTC steps; the two truths its 02 UTC step with
the water column moved 4 m up in one (the warm deep water, and the change of temperature with
depth, nearer the surface) and 4 m down in the other. A depth plan that followed what the
vehicles measure would fly the two differently.

The 2 h mission makes four decisions, two at launch on the forecast alone (the same over both
truths) and two after 50 minutes of measurements. The depth-plan options that read the learned
model, flown here with a 60 m dwell: ``yoyo_span_tolerance = 0.1`` does tell the truths apart
(those two legs yo-yo down to 12.5 m over the raised column, to 4.5 m over the lowered one, whose
learned vertical range is longer), 0.05 and 0.02 do not; ``surface_hold_share`` compares the
surface hold's share of the yo-yo's variance reduction, 0.629 over the raised column and 0.645
over the lowered one at those legs, so only a share between the two would tell them apart (0.6
holds the surface on both, 0.8 on neither). On the forecast-error suite the tolerance of 0.1
mapped the volume worse (coast-calm 1.94 times the yo-yo lawnmower's final MAE on seed 0,
smooth 1.12-1.25) and the share of 0.8 worse too (1.02 against 0.97 on five areas; see
docs/benchmarks.md, "Time at the surface"), so the volume scenario uses neither and this stays
a known failure.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import netCDF4
import numpy as np
import pytest
from ocean_variants import embedded_ocean, write_sinmod

from auvsampler.drive.simulated import Simulation
from auvsampler.mission.scenarios import load_scenario

SHIFT_M = 4.0


def column_moved_up(shift_m: float, path: Path) -> Path:
    """The embedded ocean with its last step's water column moved ``shift_m`` up (negative:
    down): the temperature at depth ``z`` is the one that was at ``z + shift_m``."""
    ocean = embedded_ocean()
    z = ocean.zc_m
    last = ocean.temperature_c[-1]
    moved = np.full_like(last, np.nan)
    for j in range(last.shape[1]):
        for i in range(last.shape[2]):
            column = last[:, j, i]
            sea = np.isfinite(column)
            if sea.sum() < 2:
                moved[:, j, i] = column
                continue
            moved[sea, j, i] = np.interp(z[sea] + shift_m, z[sea], column[sea])
    ocean.temperature_c[-1] = moved
    return write_sinmod(ocean, path)  # in degrees C


def depth_plans(run: Path) -> list[tuple[str, str]]:
    """Each leg's vehicle and depth plan, in decision order."""
    out = []
    for line in (run / "decisions.jsonl").read_text(encoding="utf-8").splitlines():
        d = json.loads(line)
        out += [(d["vehicle"], n) for n in d.get("notes", []) if n.startswith("depth:")]
    return out


def _fly(shift_m: float, work: Path) -> list[tuple[str, str]]:
    mission = load_scenario("volume").with_overrides(duration_h=2.0)
    data = column_moved_up(shift_m, work.with_suffix(".nc"))
    mission = dataclasses.replace(mission, data=dataclasses.replace(
        mission.data, file=str(data), prior_until="2016-01-14T01:00:00Z"))
    Simulation(mission, work).run()
    return depth_plans(work)


def test_the_moved_columns_are_a_different_truth(tmp_path: Path) -> None:
    moved = column_moved_up(SHIFT_M, tmp_path / "up.nc")
    with netCDF4.Dataset(moved) as ds:
        last = np.ma.filled(ds["temperature"][-1].astype(float), np.nan)
    before = embedded_ocean().temperature_c[-1]
    # the warm deep water is nearer the surface: 12.5 m is about as warm as 16.5 m was
    assert np.nanmean(last[7]) > np.nanmean(before[7]) + 0.02


@pytest.mark.xfail(strict=True, reason=(
    "the volume mission flies a yo-yo over all six layers on every leg whatever it measures: "
    "with 200 m cells and a 17 m span at 15 degrees of pitch a yo-yo crosses every layer about "
    "every 63 m, so it observes every layer of every cell it passes (97 % of the columns of "
    "the 13 h mission), and no held layer or narrower yo-yo can observe more; over both truths "
    "the depth plans are the same"))
def test_the_depth_plan_follows_the_thermocline(tmp_path: Path) -> None:
    up = _fly(SHIFT_M, tmp_path / "up")
    down = _fly(-SHIFT_M, tmp_path / "down")
    assert up and down
    assert up != down
