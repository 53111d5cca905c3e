"""A lying sensor beside an actor: the faults of ``[sensor] faults`` in the ocean-server answers
of an actor driving a vehicle-sim, flagged by quality control in its log and samples.csv and
kept out of its cells. Run inside a private network namespace (``unshare -n``)."""

from __future__ import annotations

import dataclasses

import numpy as np
from test_actor_e2e import (  # noqa: F401 - fixtures
    ActorThread,
    field,
    mission,
    ocean,
    records,
    sims,
)

from auvsampler.actor.settings import ActorSettings
from auvsampler.mission.sensor_faults import SensorFaults
from auvsampler.runs.reader import RunFolder

NAME = "lauv-simulator-1"


def test_an_actor_flags_and_keeps_out_a_spiking_stuck_sensor(tmp_path, mission, ocean,  # noqa: F811
                                                              sims):  # noqa: F811
    faults = SensorFaults(spike_rate=0.03, spike_size_c=2.0, stuck_s=180.0, stuck_start_s=300.0)
    mission = dataclasses.replace(mission, sensor=dataclasses.replace(mission.sensor,
                                                                      faults=faults))
    fleet = sims([NAME])
    out = tmp_path / "runs"
    at = ActorThread(ActorSettings(mission=mission, vehicle=NAME, out_dir=out / NAME,
                                   ocean_port=ocean.address[1], place=True, peers=(),
                                   duration_s=0.3 * 3600), fleet.sims[NAME])
    summary = at.join()
    assert at.error is None, at.error
    pv = summary["per_vehicle"][NAME]
    assert pv["sensor_faults"]["spiked"] > 0 and pv["sensor_faults"]["stuck"] > 100
    assert pv["qc"]["fail"] >= pv["sensor_faults"]["spiked"] + pv["sensor_faults"]["stuck"] - 60
    logged = records(out, NAME, "sample")
    flags = np.array([r["qc"] for r in logged])
    assert (flags == 4).sum() == pv["qc"]["fail"]
    run = RunFolder.load(out / NAME)
    np.testing.assert_array_equal(run.samples["qc_flag"], flags)
    # every filed sample is in one cell; the failed ones in none
    cells = records(out, NAME, "cell")
    grid = at.actor.setup.grid
    filed = [r for r in logged if r["qc"] not in (4, 9) and r["ix"] >= 0
             and not grid.land[r["ix"], r["iy"]]]
    assert sum(r["n"] for r in cells) == len(filed)
    assert summary["mae_final"] < summary["mae_prior"]
