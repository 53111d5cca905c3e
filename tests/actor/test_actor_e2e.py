"""The IMC actor end to end on loopback: ocean server, vehicle-sims and actors, with faults.

Everything binds 127.0.0.1 on ephemeral ports. Vehicle-sims run K times fast on their own
event loop; each actor runs in its own thread with its own loop, as separate processes would.
"""

from __future__ import annotations

import asyncio
import dataclasses
import faulthandler
import logging
import math
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any

import imcpy
import numpy as np
import pytest

from auvsampler import default_data_file
from auvsampler.actor.mission_actor import MissionActor
from auvsampler.actor.settings import (
    LSF_MESSAGES,
    ActorSettings,
    actor_system_name,
    log_file,
)
from auvsampler.drive.replay import logged_decisions, replay_decisions
from auvsampler.imc.link_config import LinkConfig
from auvsampler.imc.log_folder import message_names
from auvsampler.imc.lsf import read_lsf
from auvsampler.mission.config import CommunicationConfig
from auvsampler.mission.config_parse import load_mission
from auvsampler.mission.links import LinkModel
from auvsampler.runs.actor_log import read_log
from auvsampler.runs.reader import RunFolder
from auvsampler.vehicle_sim.vehicle import VehicleSim, VehicleSimConfig
from auvsampler.vehicles.imc.vehicle import VEHICLE_SILENT_S
from oceanserver.server import ServerThread
from oceanserver.sinmod import SinmodField

K = 50.0
SIM_KEYS = {
    "scenario", "description", "data_file", "seed", "vehicles", "communication",
    "sim_seconds", "wall_seconds", "speedup_vs_real_time", "cells_sampled", "distance_m",
    "mae_prior", "rmse_prior", "mae_final", "rmse_final", "mae_hotspot_final", "mean_sd_final",
    "mae_time_mean", "truth_time_clamped", "sampling_time_clamped", "messages_sent",
    "messages_lost", "per_vehicle",
}
VEHICLE_KEYS = {
    "mae_final", "rmse_final", "mae_hotspot_final", "mean_sd_final", "mae_time_mean",
    "distance_m", "cells_sampled", "observations", "samples", "waypoints_reached", "decisions",
    "peer_cells_received", "planning_time_s", "stop_reason", "plan_restarts",
}
MISSION = """
name = "loopback"
duration_h = 1.0
[grid]
nx = 20
ny = 20
cell_size_m = 100.0
[gp]
# the fixed exponential GP (the table's own fallbacks): with the default's learning GP a
# look-ahead search on a busy machine can reach its 1 s cap before its 200 evaluations
kernel = "exponential"
[planner]
planner = "lookahead"
objective = "variance_reduction"
# the evaluation count, not the 1 s clock, ends each search (a busy machine decides alike)
max_evaluations = 200
[output]
metrics_interval_s = 120.0
snapshot_interval_s = 300.0
[[vehicles]]
name = "lauv-simulator-1"
start_cell = [0, 0]
[[vehicles]]
name = "lauv-simulator-2"
start_cell = [0, 19]
"""


@pytest.fixture(scope="module")
def field():
    return SinmodField.open(default_data_file())


@pytest.fixture
def mission(tmp_path):
    path = tmp_path / "mission.toml"
    path.write_text(MISSION)
    return load_mission(path)


@pytest.fixture
def ocean(field):
    srv = ServerThread(field, port=0)
    srv.start()
    yield srv
    srv.stop()


class Sims:
    """Vehicle-sims on one background event loop."""

    def __init__(self, names, speed_factor: float = K, **config: Any) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.sims: dict[str, VehicleSim] = {}
        for name in names:
            sim = VehicleSim(VehicleSimConfig(name=name, imc_port=0, discovery_port=0,
                                              announce_ports=(), speed_factor=speed_factor,
                                              **config))
            asyncio.run_coroutine_threadsafe(sim.start(), self.loop).result(10)
            self.sims[name] = sim

    def close(self) -> None:
        for sim in self.sims.values():
            asyncio.run_coroutine_threadsafe(sim.close(), self.loop).result(10)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)
        self.loop.close()


@pytest.fixture
def sims():
    made: list[Sims] = []

    def make(names, speed_factor: float = K, **config: Any) -> Sims:
        made.append(Sims(names, speed_factor, **config))
        return made[-1]

    yield make
    for s in made:
        s.close()


class ActorThread:
    """One actor running its mission in a thread of its own."""

    def __init__(self, settings: ActorSettings, sim: VehicleSim, discovery_port: int = 0
                 ) -> None:
        link = LinkConfig(actor_system_name(settings.vehicle), imc_port=0,
                          discovery_port=discovery_port,
                          announce_ports=(), announce_to=(("127.0.0.1", sim.discovery_port),),
                          announce_period_s=0.5)
        self.actor = MissionActor(settings, link)
        self.summary: dict[str, Any] | None = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 10
        while self.actor.discovery_port is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert self.actor.discovery_port is not None, "actor did not start"

    def _run(self) -> None:
        try:
            self.summary = asyncio.run(self.actor.run_mission())
        except BaseException as exc:  # noqa: BLE001 - reported by join()
            self.error = exc

    def join(self, timeout_s: float = 120.0) -> dict[str, Any] | None:
        self.thread.join(timeout_s)
        if self.thread.is_alive():
            faulthandler.dump_traceback(sys.stderr)  # where it hangs, for the report
            raise AssertionError(f"actor did not finish within {timeout_s} s")
        return self.summary


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_actors(mission, names, out: Path, sims_: Sims, ocean_port: int,
                 discovery_port: int = 0, **kwargs) -> dict[str, ActorThread]:
    actors = {}
    for name in names:
        settings = ActorSettings(mission=mission, vehicle=name, out_dir=out / name,
                                 ocean_port=ocean_port, place=True,
                                 peers=tuple(n for n in names if n != name), **kwargs)
        actors[name] = ActorThread(settings, sims_.sims[name], discovery_port)
    for name, at in actors.items():  # tell each actor where its peers listen
        others = tuple(("127.0.0.1", actors[o].actor.discovery_port) for o in names
                       if o != name)
        at.actor.config.announce_to = at.actor.config.announce_to + others
    return actors


def wait_for(cond, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def records(out: Path, name: str, kind: str | None = None) -> list[dict[str, Any]]:
    recs = read_log(log_file(out / name, name))
    return recs if kind is None else [r for r in recs if r["k"] == kind]


def own_ids(out: Path, name: str) -> list[str]:
    return [r["id"] for r in records(out, name, "cell")]


def events(out: Path, name: str, what: str) -> list[dict[str, Any]]:
    return [r for r in records(out, name, "event") if r["what"] == what]


def model_ids(actor: MissionActor) -> list[str]:
    return [o.sample_id for o in actor.core.model.observations]


def assert_no_plan_trouble(out: Path, name: str) -> None:
    assert events(out, name, "plan_ended") == []
    assert events(out, name, "plan_restart") == []
    lsf = list(read_lsf(out / name / f"imc-{name}" / "Data.lsf.gz"))
    frs = imcpy.FollowRefState.StateEnum
    assert not [m for m in lsf if isinstance(m, imcpy.FollowRefState) and m.state == frs.TIMEOUT]
    failures = [m.info for m in lsf if isinstance(m, imcpy.PlanControl)
                and m.type == imcpy.PlanControl.TypeEnum.FAILURE]
    # no refusal: no STOP is sent once MANDONE has ended the plan
    assert not failures, failures


def test_two_actors_drive_sample_share_and_write_run_folders(tmp_path, mission, ocean, sims,
                                                            caplog):
    names = [v.name for v in mission.vehicles]
    fleet = sims(names)
    out = tmp_path / "runs"
    caplog.set_level(logging.INFO, logger="auvsampler")
    actors = start_actors(mission, names, out, fleet, ocean.address[1], duration_s=0.3 * 3600)
    summaries = {n: a.join() for n, a in actors.items()}
    # a normal end warns of nothing (neither the actors nor the vehicle-sims)
    warned = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert not warned, warned
    for name, at in actors.items():
        assert at.error is None, at.error
        s = summaries[name]
        pv = s["per_vehicle"][name]
        assert set(s) >= SIM_KEYS and set(pv) >= VEHICLE_KEYS
        # the planner may stop a little early when its distance budget is spent
        assert pv["stop_reason"] in ("mission time over", "distance budget spent")
        assert s["sim_seconds"] == 1080.0
        assert pv["waypoints_reached"] >= 6, pv
        assert pv["samples"] >= 900 and pv["observations"] >= 10
        assert pv["plan_restarts"] == 0
        assert_no_plan_trouble(out, name)
        # the logged inputs, fed to a core built as the fast simulator builds it, give the
        # decisions the actor made (peers' cells and states included)
        logged = logged_decisions(log_file(out / name, name))
        assert len(logged) >= 6 and records(out, name, "peer_state")
        assert replay_decisions(mission, log_file(out / name, name), name) == logged
        # the vehicle was at each planned waypoint when it was reported reached
        wps = records(out, name, "waypoint")
        set_cells = [tuple(r["cell"]) for r in wps if r["event"] == "set"]
        reached = [r for r in wps if r["event"] == "reached"]
        assert [tuple(r["cell"]) for r in reached] == set_cells[:len(reached)]
        # XY_NEAR is 15 m; the last EstimatedState may be one 50x tick (4 m) old
        assert max(r["distance_m"] for r in reached) < 22.0
        # the run folder reads back like a simulator's
        run = RunFolder.load(out / name)
        assert len(run.samples) == pv["samples"]
        assert len(run.metrics_for(name)) >= 9 and len(run.snapshots) >= 4
        assert len(run.decisions) >= pv["decisions"]
        assert set(run.cells.select("vehicle", name).sample_id) == set(own_ids(out, name))
        lsf_kinds = message_names(read_lsf(out / name / f"imc-{name}"))
        assert {"Announce", "Heartbeat", "EstimatedState", "GpsFix", "PlanControl",
                "Reference", "FollowRefState", "HistoricData"} <= lsf_kinds
        assert lsf_kinds <= set(LSF_MESSAGES)  # the messages its IMC.xml is checked for
    # each model holds the other's cells (all but those closed in the last 120 s of mission
    # time, 2.4 s of wall time at 50x: on a busy machine the last share may not go out)
    for a, b in (names, names[::-1]):
        cells = records(out, b, "cell")
        theirs = {r["id"] for r in cells if r["t"] < cells[-1]["t"] - 120.0}
        assert theirs and theirs <= set(model_ids(actors[a].actor))
        assert len(set(model_ids(actors[a].actor))) == len(model_ids(actors[a].actor))
        assert summaries[a]["per_vehicle"][a]["peer_cells_received"] >= len(theirs)


def test_a_late_vehicle_waits_for_its_start_time(tmp_path, mission, ocean, sims):
    name = "lauv-simulator-1"
    v0 = dataclasses.replace(mission.vehicle(name), start_time_s=600.0)
    mission = dataclasses.replace(mission, vehicles=[v0, *mission.vehicles[1:]])
    fleet = sims([name], speed_factor=100.0)
    out = tmp_path / "runs"
    at = start_actors(mission, [name], out, fleet, ocean.address[1], duration_s=0.3 * 3600)[name]
    summary = at.join()
    assert at.error is None, at.error
    sample_t = [r["t"] for r in records(out, name, "sample")]
    first_set = [r["t"] for r in records(out, name, "waypoint") if r["event"] == "set"][0]
    assert sample_t and min(sample_t) >= 600.0 and first_set >= 600.0
    # the budget is the speed over the time left after the start, as in the simulator
    assert summary["per_vehicle"][name]["distance_m"] <= v0.speed_m_s * 480.0 + 30.0


def test_ocean_server_away_and_back(tmp_path, mission, field, sims):
    name = "lauv-simulator-1"
    fleet = sims([name], speed_factor=100.0)
    srv = ServerThread(field, port=0)
    port = srv.start()[1]
    out = tmp_path / "runs"
    at = start_actors(mission, [name], out, fleet, port, duration_s=0.3 * 3600)[name]
    actor = at.actor
    try:
        wait_for(lambda: actor.mission_time_s > 250, 60, "mission time 250 s")
        srv.stop()
        t_down = actor.mission_time_s
        wait_for(lambda: actor.mission_time_s > t_down + 500, 60, "500 s without the server")
        srv = ServerThread(field, port=port)  # the same port again
        srv.start()
        t_up = actor.mission_time_s
    finally:
        summary = at.join()
        srv.stop()
    assert at.error is None, at.error
    pv = summary["per_vehicle"][name]
    assert pv["plan_restarts"] == 0
    assert events(out, name, "ocean_lost") and events(out, name, "ocean_back")
    reached = [r["t"] for r in records(out, name, "waypoint") if r["event"] == "reached"]
    assert any(t_down + 30 < t < t_up for t in reached), "no waypoint reached while it was away"
    sample_t = np.array([r["t"] for r in records(out, name, "sample")])
    assert (sample_t > t_up + 100).sum() > 50, "no samples after the server came back"
    # the points of the outage waited for the server and were answered when it came back
    assert summary["ocean_samples_missing"] == 0
    during = np.concatenate([[t_down], sample_t[(sample_t > t_down) & (sample_t < t_up)], [t_up]])
    assert np.diff(during).max() < 30.0
    assert len(set(sample_t.tolist())) == len(sample_t), "a point was sampled twice"


def test_a_silent_peer_is_done_without_and_merged_later(tmp_path, mission, ocean, sims):
    names = [v.name for v in mission.vehicles]
    fleet = sims(names, speed_factor=100.0)
    out = tmp_path / "runs"
    actors = start_actors(mission, names, out, fleet, ocean.address[1], duration_s=0.35 * 3600,
                          peer_silence_s=120.0)  # 1.2 s of wall time at 100x
    quiet, other = actors[names[0]].actor, actors[names[1]].actor

    def heard(actor: MissionActor, peer: str) -> bool:
        state = actor.core.peers.get(peer) if actor.runner is not None else None
        return state is not None and state.heard_time_s > -math.inf

    try:
        # on a busy machine one actor may start seconds (hundreds of mission seconds) later
        wait_for(lambda: quiet.mission_time_s > 200 and heard(quiet, names[1])
                 and heard(other, names[0]), 90, "mission time 200 s, each heard by the other")
        cut = LinkModel(CommunicationConfig(mode="link", loss_probability=1.0),
                        np.random.default_rng(0))
        quiet.set_link_model(cut)
        t_cut = quiet.mission_time_s
        wait_for(lambda: quiet.mission_time_s > t_cut + 400, 60, "400 s of silence")
        # the log is flushed every 2 s of wall time (200 s at 100x): wait until it shows a
        # cell closed while cut off
        wait_for(lambda: any(r["t"] > t_cut + 50 for r in records(out, names[0], "cell")), 60,
                 "a cell closed while cut off, in the log")
        silent_ids = set(own_ids(out, names[0]))
        t_back = other.mission_time_s  # the peer's clock: its records are in its own time
        quiet.set_link_model(LinkModel(mission.communication, np.random.default_rng(1)))
    finally:
        summaries = {n: a.join() for n, a in actors.items()}
    for n, at in actors.items():
        assert at.error is None, at.error
        reached = [r["t"] for r in records(out, n, "waypoint") if r["event"] == "reached"]
        assert any(t_cut < t < t_cut + 400 for t in reached), "stopped while cut off"
        assert any(t > t_cut + 450 for t in reached), "stopped after the link came back"
    assert cut.lost > 0 and summaries[names[0]]["messages_lost"] >= cut.lost
    assert events(out, names[1], "peer_silent") and len(events(out, names[1], "peer_heard")) >= 2
    heard_again = events(out, names[1], "peer_heard")[-1]["t"]
    # heard again after the silence began (a datagram sent before the cut may still be read
    # late on a busy machine, so the last "heard" may come before the link returned)
    assert heard_again > t_cut + 120
    # the cells measured while the link was down reached the peer after it came back
    during = {r["id"] for r in records(out, names[0], "cell") if r["t"] > t_cut + 50}
    during &= silent_ids
    assert during and during <= set(model_ids(other))
    # (not before the link came back; reading the clock and restoring the link are a moment
    # apart, 10 s at 100x)
    got = {r["id"]: r["recv_t"] for r in records(out, names[1], "peer_cell")}
    assert all(got[i] >= t_back - 10.0 for i in during), (t_back, sorted(got[i] for i in during))
    # the quiet one kept hearing its peer while its own messages were lost (on a busy machine
    # a second's pause, 100 s at 100x, may still count as a silence now and then)
    assert any(t_cut < r["recv_t"] < t_cut + 400 for r in records(out, names[0], "peer_cell"))


def test_a_killed_actor_resumes_from_its_log(tmp_path, mission, ocean, sims):
    name = "lauv-simulator-1"
    # the restarted actor hears the vehicle's periodic Announce on the same discovery port
    disc = free_udp_port()
    fleet = sims([name], speed_factor=100.0, announce_to=(("127.0.0.1", disc),),
                 announce_period_s=1.0)
    out = tmp_path / "runs"
    at = start_actors(mission, [name], out, fleet, ocean.address[1], discovery_port=disc,
                      duration_s=0.3 * 3600)[name]
    wait_for(lambda: at.actor.waypoints_reached >= 4, 60, "four waypoints")
    at.actor.abort()  # no MANDONE, no summary: as if the process died
    at.join(30)
    assert isinstance(at.error, asyncio.CancelledError)
    before = records(out, name)
    assert not [r for r in before if r["k"] == "end"]
    assert not (out / name / "summary.json").exists()
    ids_before = own_ids(out, name)
    samples_before = [r["t"] for r in before if r["k"] == "sample"]
    reached_before = sum(1 for r in before if r["k"] == "waypoint" and r["event"] == "reached")

    settings = ActorSettings(mission=mission, vehicle=name, out_dir=out / name,
                             ocean_port=ocean.address[1], place=True, peers=(), resume=True)
    again = ActorThread(settings, fleet.sims[name], disc)
    summary = again.join()
    assert again.error is None, again.error
    pv = summary["per_vehicle"][name]
    assert summary["resumes"] == 1
    assert summary["sim_seconds"] == pytest.approx(1080.0)
    assert pv["waypoints_reached"] >= reached_before + 2
    after = records(out, name)
    assert [r["k"] for r in after].count("mission") == 1 and [r["k"] for r in after][-1] == "end"
    # no logged sample lost, none assimilated twice
    samples_t = [r["t"] for r in after if r["k"] == "sample"]
    assert samples_t[:len(samples_before)] == samples_before
    assert all(b > a for a, b in zip(samples_t, samples_t[1:], strict=False))
    run = RunFolder.load(out / name)
    assert np.array_equal(run.samples["time_s"], np.array(samples_t))
    cells = [r for r in after if r["k"] == "cell"]
    ids = [r["id"] for r in cells]
    assert ids[:len(ids_before)] == ids_before and len(set(ids)) == len(ids)
    assert sorted(model_ids(again.actor)) == sorted(ids)
    seqs = [int(i.rpartition("/")[2]) for i in ids]
    assert seqs == list(range(len(seqs)))  # the numbering went on where it stopped
    grid = again.actor.setup.grid
    in_grid = [r for r in after if r["k"] == "sample" and r["ix"] >= 0
               and not grid.land[r["ix"], r["iy"]]]
    assert sum(r["n"] for r in cells) == len(in_grid)  # every sample in exactly one cell
    assert pv["samples"] == len(samples_t) and pv["observations"] == len(ids)
    assert math.isfinite(pv["mae_final"])


def test_a_rebooted_vehicle_is_placed_back_and_driven_on(tmp_path, mission, ocean, sims):
    name = "lauv-simulator-1"
    fleet = sims([name], speed_factor=100.0)
    old = fleet.sims[name]
    out = tmp_path / "runs"
    at = start_actors(mission, [name], out, fleet, ocean.address[1], duration_s=0.3 * 3600)[name]
    actor = at.actor
    try:
        wait_for(lambda: actor.waypoints_reached >= 3, 60, "three waypoints")
        reached = actor.waypoints_reached
        t_reboot = actor.mission_time_s
        ports = (old.imc_port, old.discovery_port)
        asyncio.run_coroutine_threadsafe(old.close(), fleet.loop).result(10)
        time.sleep(VEHICLE_SILENT_S + 1.0)
        # the same vehicle comes back on the same ports, at its default place, clock reset
        new = VehicleSim(VehicleSimConfig(name=name, imc_port=ports[0], discovery_port=ports[1],
                                          announce_ports=(), speed_factor=100.0,
                                          announce_to=(("127.0.0.1", actor.discovery_port),),
                                          announce_period_s=1.0))
        asyncio.run_coroutine_threadsafe(new.start(), fleet.loop).result(10)
        fleet.sims[name] = new
        wait_for(lambda: actor.waypoints_reached >= reached + 2, 60, "two more waypoints")
    finally:
        summary = at.join()
    assert at.error is None, at.error
    assert events(out, name, "plan_ended") and events(out, name, "plan_restart")
    assert [e for e in events(out, name, "placed") if e["t"] >= t_reboot]
    # the log tells the story: gone, back elsewhere, the plan ended, placed back, restarted
    story = [(e["what"], e) for e in records(out, name, "event") if e["t"] >= t_reboot - 1.0]
    order = [w for w, _ in story if w in ("vehicle_silent", "vehicle_back", "plan_ended",
                                          "placed", "plan_restart", "plan_active")]
    assert order[:2] == ["vehicle_silent", "vehicle_back"], order
    placed = order.index("placed")
    assert "plan_ended" in order[2:placed], order
    assert order[placed + 1:placed + 3] == ["plan_restart", "plan_active"], order
    back = next(e for w, e in story if w == "vehicle_back")
    assert back["away_s"] >= VEHICLE_SILENT_S and back["moved_m"] > 1000.0  # Porto
    pv = summary["per_vehicle"][name]
    assert pv["plan_restarts"] >= 1 and summary["sim_seconds"] == 1080.0
    assert pv["distance_m"] < 1.6 * 1080 * 1.3  # the jump to and from Porto is not travel
    sample_t = [r["t"] for r in records(out, name, "sample")]
    assert all(b > a for a, b in zip(sample_t, sample_t[1:], strict=False))
    # XY_NEAR is 15 m; the last EstimatedState may be one 100x tick (8 m) old
    assert max(r["distance_m"] for r in records(out, name, "waypoint")
               if r["event"] == "reached") < 25.0
