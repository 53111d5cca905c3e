"""The run folder and log of one IMC actor.

:class:`ActorRecords` checks the run folder and reads back the log of a mission it resumes
(before anything is written), lays out the IMC log folder (its IMC.xml), opens both before
the mission clock starts (the config, the
fields and the recorder every transport writes through; a resumed log is replayed into the run
folder), writes status and event records as the mission goes, and closes both: at the end after
the summary, the last status and the end record; after a crash where they are. Its counters
carry on from the runs it resumes.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from auvsampler.imc import (
    IMC_XML_GZ,
    ImcSpecError,
    LogFolderBusy,
    compress_leftover,
    installed_imc_xml,
    write_imc_xml,
)
from auvsampler.mission import ConfigError, MissionRunner, MissionSetup, mission_to_toml
from auvsampler.runs import (
    LOG_FORMAT_VERSION,
    ResumeState,
    RunRecorder,
    RunWriter,
    SampleLog,
    read_log,
    read_snapshots,
    resume_state,
)

logger = logging.getLogger("auvsampler.actor")


class ActorRecords:
    """The run folder ``out_dir`` and the log ``log_path`` of vehicle ``name`` (see the
    module)."""

    def __init__(self, out_dir: Path, log_path: Path, name: str) -> None:
        self.out_dir = Path(out_dir)
        self.log_path = log_path
        self.name = name
        self.recorder: RunRecorder | None = None
        self.wall0 = time.monotonic()
        """When this run began (wall clock, monotonic)."""
        self.prior_wall_s = 0.0
        self.prior_missing = 0
        self.prior_restarts = 0
        self._last_status_wall = -math.inf

    # -- before the mission -------------------------------------------------------------------
    def check_out_dir(self, resume: bool) -> None:
        """A run folder to start in (empty or new), or one holding the log to resume."""
        out = self.out_dir
        if out.exists() and not out.is_dir():
            raise ConfigError(f"--out {out} exists and is not a folder")
        if resume:
            if not self.log_path.exists():
                raise ConfigError(f"nothing to resume: {self.log_path} does not exist")
        elif out.is_dir() and any(out.iterdir()):
            raise ConfigError(f"run folder {out} is not empty; choose another --out, or "
                              "--resume the mission logged there")
        out.mkdir(parents=True, exist_ok=True)

    def prepare_imc_log(self, folder: Path, earlier: list[Path], names: tuple[str, ...],
                        system_name: str) -> None:
        """Write IMC.xml.gz into this run's IMC log folder (fetched into the cache the first
        time) and complete the ``earlier`` ones of the mission (a Data.lsf left plain is
        gzipped). Without the IMC.xml (offline) the mission runs all the same: one warning
        says how to add it later."""
        try:
            spec = installed_imc_xml(names)
        except ImcSpecError as exc:
            spec = None
            logger.warning("%s: the IMC log folder %s has no %s (%s); add it later with "
                           "`auvsampler neptus-log %s`", system_name, folder, IMC_XML_GZ, exc,
                           self.out_dir)
        for old in earlier:
            try:
                compress_leftover(old)
                if spec is not None and not (old / IMC_XML_GZ).exists():
                    write_imc_xml(old, spec)
            except (LogFolderBusy, OSError) as exc:
                logger.warning("%s: %s left as it is: %s", system_name, old, exc)
        if spec is not None:
            try:
                write_imc_xml(folder, spec)
            except OSError as exc:
                logger.warning("%s: cannot write %s (%s); add it later with `auvsampler "
                               "neptus-log %s`", system_name, folder / IMC_XML_GZ, exc,
                               self.out_dir)
                return
            logger.info("%s: %s IMC %s (md5 %s) from %s", system_name, folder / IMC_XML_GZ,
                        spec.version, spec.md5, spec.source)

    def read(self, resume: bool, system_name: str
             ) -> tuple[list[dict[str, Any]], ResumeState | None]:
        """The log's records and the state they resume (nothing without ``resume``)."""
        records = read_log(self.log_path) if resume else []
        if resume and not records:
            logger.warning("%s: %s is empty; starting the mission afresh", system_name,
                           self.log_path)
        state = resume_state(records, self.name) if records else None
        if state is not None and state.ended:
            logger.warning("%s: the logged mission had ended; carrying on", system_name)
        return records, state

    def open(self, setup: MissionSetup, depth_m: float, records: list[dict[str, Any]],
             state: ResumeState | None) -> RunRecorder:
        """Open the log (appending when resuming) and the run folder, replaying ``records``
        into it when resuming."""
        snapshots = read_snapshots(self.out_dir) if state is not None else []
        log = SampleLog(self.log_path, append=state is not None)
        writer = RunWriter(self.out_dir, overwrite=True, flush_interval_s=0.5,
                           snapshot_interval_s=0.0)
        mission = setup.mission.with_overrides(duration_h=setup.duration_s / 3600.0)
        writer.write_config(mission_to_toml(mission))
        writer.write_fields(setup.grid, setup.fields.prior_c, setup.fields.truth_c,
                            setup.fields.truth_time_posix_s)
        self.recorder = RunRecorder(writer, setup.grid, self.name, depth_m, log)
        if state is not None:
            self.recorder.replay(records, snapshots)
            self.prior_restarts = state.plan_restarts
            self.prior_wall_s = state.wall_seconds
            self.prior_missing = state.ocean_samples_missing
        return self.recorder

    # -- as the mission goes ------------------------------------------------------------------
    def write_start(self, setup: MissionSetup, state: ResumeState | None, t_s: float,
                    vehicle_now_s: float, start_posix_s: float, system_name: str, imc_id: int
                    ) -> None:
        """The first record of this run: the mission's (its clock counts from vehicle time
        ``start_posix_s``), or a resume's (at mission time ``t_s``, vehicle time
        ``vehicle_now_s``)."""
        assert self.recorder is not None and self.recorder.log is not None
        log = self.recorder.log
        if state is None:
            log.write("mission", vehicle=self.name, system=system_name, imc_id=imc_id,
                      mission=setup.mission.name, mission_start_posix_s=start_posix_s,
                      duration_s=setup.duration_s, version=LOG_FORMAT_VERSION)
        else:
            log.write("resume", t=t_s, vehicle_posix_s=vehicle_now_s, resumes=state.resumes + 1)

    def counters(self, runner: MissionRunner | None, ocean_missing: int, plan_restarts: int
                 ) -> dict[str, Any]:
        """The counters of the status records and the summary (all runs of the mission)."""
        return {
            "wall_seconds": round(self.prior_wall_s + time.monotonic() - self.wall0, 3),
            "messages_sent": runner.messages_sent if runner else 0,
            "messages_lost": runner.messages_lost if runner else 0,
            "message_bytes_sent": runner.bytes_sent if runner else 0,
            "messages_out_of_range": runner.messages_out_of_range if runner else 0,
            "ocean_samples_missing": self.prior_missing + ocean_missing,
            "plan_restarts": plan_restarts,
            "peer_rejects": _peer_rejects(runner),
            "sensor": {} if runner is None else {
                k: v for r in runner.runners.values() for k, v in r.sensor_counts().items()},
        }

    def status_due(self, period_s: float) -> bool:
        """Whether ``period_s`` wall seconds have passed since the last status record."""
        return time.monotonic() - self._last_status_wall >= period_s

    def write_status(self, t_s: float, counters: Mapping[str, Any]) -> None:
        self._last_status_wall = time.monotonic()
        if self.recorder is not None and self.recorder.log is not None:
            self.recorder.log.write("status", t=round(t_s, 3), **counters)

    def event(self, t_s: float, what: str, **info: Any) -> None:
        if self.recorder is not None:
            self.recorder.event(round(t_s, 3), what, **info)

    # -- the end ------------------------------------------------------------------------------
    def close(self, summary: dict[str, Any], t_end_s: float, reason: str,
              counters: Mapping[str, Any]) -> None:
        """The summary, the last status and the end record; then both files closed."""
        recorder = self.recorder
        assert recorder is not None and recorder.log is not None
        assert recorder.writer is not None
        recorder.writer.write_summary(summary)
        self.write_status(t_end_s, counters)
        recorder.log.write("end", t=round(t_end_s, 3), reason=reason)
        recorder.writer.close()
        recorder.log.close()

    def close_after_crash(self) -> None:
        """What a crash leaves: files closed where they are, nothing more written."""
        if self.recorder is not None:
            assert self.recorder.log is not None and self.recorder.writer is not None
            self.recorder.log.close(wait_s=0.0)
            if not self.recorder.writer.closed:
                self.recorder.writer.close()


def _peer_rejects(runner: MissionRunner | None) -> dict[str, dict[str, int]]:
    """What this vehicle refused of its peers, per peer and reason (this run of the actor)."""
    if runner is None:
        return {}
    out: dict[str, dict[str, int]] = {}
    for r in runner.runners.values():
        if r.sharing is not None and r.sharing.checks is not None:
            for peer, reasons in r.sharing.checks.by_peer().items():
                for reason, n in reasons.items():
                    out.setdefault(peer, {})[reason] = out.get(peer, {}).get(reason, 0) + n
    return out
