"""The fast simulator: the mission runner with kinematic vehicles on a simulated clock.

Every vehicle of the mission is driven in this process: kinematic vehicles
(:mod:`auvsampler.vehicles.kinematic`), the ocean field read in process, sharing messages
carried on the clock through the mission's link model: the actor's messages, with their sizes
and content, as light objects (:mod:`auvsampler.imc.share_packets`). With a perfect
link every vehicle knows the same at the same time, so the vehicles share one GP (exactly
equivalent to one each, and that GP is the combined map); otherwise a separate combined GP
holds every vehicle's cells.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from auvsampler.blas_threads import one_blas_thread
from auvsampler.imc import PacketCodec
from auvsampler.mission import (
    MissionConfig,
    MissionRunner,
    MissionSetup,
    OceanTime,
    VehicleSettings,
    fleet_summary,
    mission_to_toml,
    open_mission,
)
from auvsampler.runs import (
    RAW_SAMPLES_KEY,
    SUMMARY_FILE,
    RunRecorder,
    RunWriter,
    export_run,
)
from auvsampler.vehicles import FieldSensor, InProcessCarrier, KinematicVehicle, SimClock
from oceanserver import OceanField

SIM_IMC_ID_BASE = 0x4100
"""IMC ids stamped on simulated vehicles' cells (the wire format needs one; sizes match)."""


@dataclass
class SimulationResult:
    """What a simulated mission produced."""

    summary: dict[str, Any]
    out_dir: Path | None
    metrics: list[dict[str, Any]] = field(default_factory=list)


class Simulation:
    """One simulated mission; :meth:`run` executes it and writes the run folder."""

    def __init__(self, mission: MissionConfig, out_dir: str | Path | None = None, *,
                 overwrite: bool = False,
                 progress: Callable[[float, float], None] | None = None,
                 stage: Callable[[str], None] | None = None,
                 raw_samples: bool = True) -> None:
        self.out_dir = None if out_dir is None else Path(out_dir)
        self.overwrite = overwrite
        self.raw_samples = raw_samples
        """Whether the run folder gets samples.csv and samples.nc (what is simulated is the
        same either way)."""
        self.progress = progress
        self.stage = stage or (lambda _: None)
        """Told each start-up step in words as it begins."""
        # The GP's products are small; BLAS threads only contend with each other there (on a
        # busy machine the pre-mission estimate took 17-27 s with them, 0.5 s without).
        with one_blas_thread():
            self.setup: MissionSetup = open_mission(mission, stage=self.stage)
        self.mission = self.setup.mission
        self.writer: RunWriter | None = None
        self.runner: MissionRunner | None = None

    def _assemble(self) -> None:
        setup, out = self.setup, self.setup.mission.output
        if setup.mission.gp.learning == "online":
            self.stage("the pre-mission estimate of the GP's hyperparameters")
        self.clock = SimClock(self._advance)
        # the fast simulator samples the ocean file in process (an actor keeps its times only)
        self.sensor = FieldSensor(cast(OceanField, setup.field), OceanTime(setup))
        self.carrier = InProcessCarrier(self.clock)
        self.vehicles: dict[str, KinematicVehicle] = {}
        self.recorders: dict[str, RunRecorder] = {}
        recorders = self.recorders
        for v in setup.vehicles:
            east, north = setup.grid.cell_east_north_m(*v.start_cell)
            self.vehicles[v.name] = KinematicVehicle(
                v.name, setup.grid, (float(east), float(north)), v.depth_m, v.speed_m_s,
                v.start_time_s, self.clock, setup.mission.sensor.sample_interval_s,
                out.track_interval_s, prefetch=self.sensor.prefetch,
                max_pitch_deg=v.max_pitch_deg)
            recorders[v.name] = RunRecorder(self.writer, setup.grid, v.name, v.depth_m)
        self.runner = MissionRunner(
            setup, [v.name for v in setup.vehicles], vehicles=self.vehicles,
            sensor=self.sensor, clock=self.clock, carrier=self.carrier, recorders=recorders,
            codec=_codec(setup), metrics_sink=self._metrics_sink, combined_map=True)
        self.carrier.bind(self.runner.received)
        for vehicle in self.vehicles.values():
            vehicle.bind(self.runner)

    def _advance(self, names: Sequence[str], t_s: float, exact: bool = True) -> None:
        for name in names:
            self.vehicles[name].advance(t_s, exact)

    def _metrics_sink(self, row: dict[str, Any], snapshot: Any) -> None:
        if self.writer is not None:
            self.writer.add_metrics(**row)
            if snapshot is not None:
                self.writer.add_snapshot(row["time_s"], row["model"], *snapshot)

    def run(self) -> SimulationResult:
        wall0 = time.perf_counter()
        with one_blas_thread():
            self._assemble()  # before the run folder exists: a bad set-up leaves nothing
        if self.out_dir is not None:
            # snapshots.npz is written once, at the end: rewriting it every minute of wall time
            # as it grew took ~8 % of a 40 000-cell run (a run cut short has no summary.json
            # either way)
            self.writer = RunWriter(self.out_dir, overwrite=self.overwrite,
                                    snapshot_interval_s=math.inf, keep_samples=True,
                                    raw_samples=self.raw_samples)
            for recorder in self.recorders.values():
                recorder.bind(self.writer)
        try:
            # The GP's products are small; BLAS threads only contend with each other there.
            with one_blas_thread():
                summary = self._run(wall0)
        finally:
            if self.writer is not None:
                self.writer.close()
        if self.writer is not None:
            if not self.raw_samples:
                summary[RAW_SAMPLES_KEY] = False
            # Last, so a folder with a summary is a finished run.
            _write_json_atomic(self.writer.path / SUMMARY_FILE, summary)
            self.stage("writing map.nc and samples.nc" if self.raw_samples else
                       "writing map.nc")
            # samples.csv as written, kept in memory: reading it back took ~7 % of a 13 h run
            export_run(self.writer.path, samples=self.writer.kept_samples())
        assert self.runner is not None
        return SimulationResult(summary, self.out_dir, self.runner.metrics_rows)

    def _run(self, wall0: float) -> dict[str, Any]:
        setup, runner = self.setup, self.runner
        assert runner is not None
        if self.writer is not None:
            self.writer.write_config(mission_to_toml(setup.mission))
            self.writer.write_fields(setup.grid, setup.fields.prior_c, setup.fields.truth_c,
                                     setup.fields.truth_time_posix_s)
        end_s = setup.duration_s
        told = self.progress
        progress = None if told is None else (lambda t: told(t, end_s))
        runner.begin(0.0)
        self.clock.run_until(end_s, progress)
        self._advance(list(self.vehicles), end_s)
        runner.finish(end_s)
        self.clock.run_due()
        runner.record_metrics(end_s, snapshot=True)
        if self.progress is not None:
            self.progress(end_s, end_s)
        return fleet_summary(setup, runner, time.perf_counter() - wall0,
                             sampling_time_clamped=self.sensor.time_clamped)


def _codec(setup: MissionSetup) -> Callable[[VehicleSettings], PacketCodec]:
    def codec(v: VehicleSettings) -> PacketCodec:
        return PacketCodec(setup.grid, SIM_IMC_ID_BASE + v.index,
                           setup.mission.communication.key_bytes())
    return codec


def _write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def run_mission(mission: MissionConfig, out_dir: str | Path | None = None, *,
                overwrite: bool = False,
                progress: Callable[[float, float], None] | None = None,
                stage: Callable[[str], None] | None = None,
                raw_samples: bool = True) -> SimulationResult:
    """Simulate one mission and (when ``out_dir`` is given) write its run folder (without
    samples.csv and samples.nc unless ``raw_samples``)."""
    return Simulation(mission, out_dir, overwrite=overwrite, progress=progress,
                      stage=stage, raw_samples=raw_samples).run()
