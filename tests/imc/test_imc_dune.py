"""The IMC link against a real DUNE simulator (skipped unless one is available).

Set AUVSAMPLER_DUNE to DUNE's build directory (or the `dune` executable) and optionally
AUVSAMPLER_DUNE_CONFIG (default lauv-simulator-1). DUNE multicasts and joins multicast groups
on every interface, so the test runs only where loopback is the sole network interface, e.g.

    sudo unshare -n sh -c 'ip link set lo up; AUVSAMPLER_DUNE=/path/to/dune/build \\
        python3 -m pytest tests/imc/test_imc_dune.py -s'

(AUVSAMPLER_DUNE_ALLOW_NETWORK=1 runs it anyway). DUNE is started from a generated config that
includes the chosen one and turns off its multicast/broadcast announces, network servers and
simulated acoustic modem (`auvsampler.imc.dune_config`).
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import ifaddr
import imcpy
import pytest

from auvsampler.imc.dune_config import (
    DEFAULT_BASE,
    DuneConfigError,
    dune_executable,
    find_etc_dir,
    is_etc_dir,
    write_dune_config,
)
from auvsampler.imc.followref_session import SessionPhase
from auvsampler.imc.link_config import LinkConfig
from auvsampler.imc.messages import displace_deg, distance_m, wants_next_reference
from auvsampler.imc.vehicle_link import VehicleLink

LAT0, LON0 = 63.43, 7.60


def _executable() -> Path:
    where = os.environ.get("AUVSAMPLER_DUNE")
    if not where:
        pytest.skip("AUVSAMPLER_DUNE is not set (DUNE build directory or executable)")
    try:
        return dune_executable(where)
    except DuneConfigError as exc:
        pytest.skip(f"AUVSAMPLER_DUNE={exc}")


def _etc_dir(exe: Path) -> Path:
    explicit = os.environ.get("AUVSAMPLER_DUNE_ETC")
    etc = Path(explicit) if explicit else find_etc_dir(exe)
    if etc is None or not is_etc_dir(etc):
        pytest.skip("cannot find DUNE's etc directory; set AUVSAMPLER_DUNE_ETC")
    return etc


def _only_loopback() -> bool:
    for adapter in ifaddr.get_adapters():
        for ip in adapter.ips:
            addr = ip.ip if isinstance(ip.ip, str) else ip.ip[0]
            if not (addr.startswith("127.") or addr == "::1"):
                return False
    return True


class DuneProcess:
    """A DUNE simulator started from a generated configuration, which can be killed (SIGKILL:
    a vehicle that loses power) and started again (a reboot), its output in one log."""

    def __init__(self, exe: Path, config, folder: Path) -> None:
        self.exe, self.config, self.folder = exe, config, folder
        self.log_path = folder / "dune.log"
        self.proc: subprocess.Popen | None = None

    def start(self) -> subprocess.Popen:
        with open(self.log_path, "ab") as log:
            self.proc = subprocess.Popen(self.config.command(self.exe), cwd=self.folder,
                                         stdout=log, stderr=subprocess.STDOUT)
        return self.proc

    def kill(self) -> None:
        assert self.proc is not None
        self.proc.kill()
        self.proc.wait(10)

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)


@pytest.fixture
def dune_process(tmp_path):
    exe = _executable()
    if not _only_loopback() and os.environ.get("AUVSAMPLER_DUNE_ALLOW_NETWORK") != "1":
        pytest.skip("DUNE test needs a loopback-only network namespace (see module docstring)")
    etc = _etc_dir(exe)
    base = os.environ.get("AUVSAMPLER_DUNE_CONFIG", DEFAULT_BASE)
    if not (etc / f"{base}.ini").is_file():
        pytest.skip(f"DUNE config {etc / base}.ini not found")
    dune = DuneProcess(exe, write_dune_config(etc, tmp_path / "etc", base=base), tmp_path)
    dune.start()
    try:
        yield dune
    finally:
        dune.stop()


@pytest.fixture
def dune(dune_process):
    return dune_process.config.vehicle, dune_process.proc, dune_process.log_path


async def _announced(link, proc, log_path) -> None:
    """Until DUNE's vehicle announces itself to ``link`` (60 s); DUNE's log named if it died."""
    try:
        await link.wait_for_vehicle(60.0)
    except TimeoutError:
        assert proc.poll() is None, f"DUNE exited: see {log_path}"
        raise


@pytest.mark.timeout(420)
def test_follow_reference_with_real_dune(dune):
    name, proc, log_path = dune
    timings: dict[str, float] = {}

    async def body():
        link = VehicleLink(LinkConfig("auvsampler-dune-test"), name)
        await link.start()
        t0 = time.monotonic()
        try:
            await _announced(link, proc, log_path)
            timings["announce_s"] = time.monotonic() - t0
            await link.wait_until(lambda: link.vehicle_entities, 30.0, what="EntityList")
            assert "Follow Reference Maneuver" in link.vehicle_entities
            t = time.monotonic()
            link.place_vehicle(LAT0, LON0)
            await link.wait_until(lambda: distance_m(link.position.lat_deg,
                                                     link.position.lon_deg, LAT0, LON0) < 10.0,
                                  30.0, what="GpsFix placement")
            timings["placement_s"] = time.monotonic() - t
            t = time.monotonic()
            session = link.start_follow_reference("auvsampler-dune-test", timeout_s=30.0)
            await link.wait_until(lambda: session.phase is SessionPhase.FOLLOWING, 20.0,
                                  what="FollowRefState naming us")
            timings["plan_start_s"] = time.monotonic() - t
            assert [r for r in session.replies if "executing maneuver" in r]
            for i, (north, east) in enumerate([(60.0, 0.0), (60.0, 60.0)]):
                lat, lon = displace_deg(LAT0, LON0, north, east)
                t = time.monotonic()
                link.send_reference(lat, lon, depth_m=0.0, speed_m_s=1.6)

                def reached(m, lat=lat, lon=lon):
                    return (m.reference is not None and wants_next_reference(m)
                            and math.isclose(math.degrees(m.reference.lat), lat, abs_tol=1e-9)
                            and math.isclose(math.degrees(m.reference.lon), lon, abs_tol=1e-9))

                frs = await link.wait_for(imcpy.FollowRefState, reached, 120.0)
                assert frs.proximity & imcpy.FollowRefState.ProximityBits.XY_NEAR
                assert distance_m(link.position.lat_deg, link.position.lon_deg, lat, lon) < 20.0
                timings[f"waypoint_{i + 1}_s"] = time.monotonic() - t
            link.send_reference(lat, lon, depth_m=0.0, speed_m_s=1.6, final=True)
            await link.wait_until(lambda: session.phase is SessionPhase.ENDED, 20.0,
                                  what="plan end after MANDONE")
            assert session.outcome == "success", session.info
            assert session.info == "plan completed"
        finally:
            await link.close()

    asyncio.run(body())
    print("\nDUNE FollowReference timings (wall s):",
          ", ".join(f"{k}={v:.1f}" for k, v in timings.items()))


ACTOR_MISSION = """
name = "dune-actor"
duration_h = 1.0
[grid]
nx = 20
ny = 20
cell_size_m = 50.0
[output]
metrics_interval_s = 60.0
snapshot_interval_s = 120.0
[[vehicles]]
name = "{name}"
start_cell = [0, 0]
"""


def _actor_beside_dune(dune, tmp_path, mission_text: str, waypoints: int) -> tuple[dict, Path]:
    """`auvsampler run --place` of ``mission_text`` against DUNE until ``waypoints`` are
    reached; returns the run's summary of the vehicle and its run folder."""
    import threading

    from auvsampler import default_data_file
    from auvsampler.actor.mission_actor import MissionActor
    from auvsampler.actor.settings import ActorSettings
    from auvsampler.mission.config_parse import load_mission
    from oceanserver.server import ServerThread
    from oceanserver.sinmod import SinmodField

    name, proc, log_path = dune
    mission_file = tmp_path / "mission.toml"
    mission_file.write_text(mission_text.format(name=name))
    mission = load_mission(mission_file)
    ocean = ServerThread(SinmodField.open(default_data_file()), port=0)
    ocean.start()
    out = tmp_path / "run"
    actor = MissionActor(ActorSettings(mission=mission, vehicle=name, out_dir=out,
                                       ocean_port=ocean.address[1], place=True, peers=()))
    result: dict = {}

    def run() -> None:
        try:
            result["summary"] = asyncio.run(actor.run_mission())
        except BaseException as exc:  # noqa: BLE001 - reported below
            result["error"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 600
        while actor.waypoints_reached < waypoints and thread.is_alive():
            assert time.monotonic() < deadline, f"fewer than {waypoints} waypoints in 600 s"
            assert proc.poll() is None, f"DUNE exited: see {log_path}"
            time.sleep(0.5)
        actor.request_finish("enough waypoints")
        thread.join(60)
    finally:
        ocean.stop()
    assert not thread.is_alive() and "error" not in result, result.get("error")
    return result["summary"]["per_vehicle"][name], out


def _no_plan_trouble(lsf: list) -> list[str]:
    """The plan replies of a log (asserting no FollowReference timeout)."""
    timeouts = [m for m in lsf if isinstance(m, imcpy.FollowRefState)
                and m.state == imcpy.FollowRefState.StateEnum.TIMEOUT]
    assert not timeouts
    return [m.info for m in lsf if isinstance(m, imcpy.PlanControl)
            and m.type != imcpy.PlanControl.TypeEnum.REQUEST]


@pytest.mark.timeout(900)
def test_actor_drives_dune_for_a_few_waypoints(dune, tmp_path):
    """`auvsampler run --place` against DUNE: placement, FollowReference, sampling, the end."""
    from auvsampler.imc.lsf import read_lsf
    from auvsampler.runs.actor_log import read_log

    name = dune[0]
    t0 = time.monotonic()
    pv, out = _actor_beside_dune(dune, tmp_path, ACTOR_MISSION, waypoints=3)
    assert pv["waypoints_reached"] >= 3 and pv["plan_restarts"] == 0
    assert pv["samples"] > 60 and pv["observations"] >= 2
    records = read_log(out / f"agent-{name}.log")
    reached = [r for r in records if r["k"] == "waypoint" and r["event"] == "reached"]
    assert max(r["distance_m"] for r in reached) < 20.0
    assert not [r for r in records if r["k"] == "event" and r["what"] == "plan_ended"]
    lsf = list(read_lsf(out / f"imc-{name}" / "Data.lsf.gz"))
    kinds = {type(m).__name__ for m in lsf}
    assert {"Announce", "Heartbeat", "EstimatedState", "GpsFix", "Reference",
            "FollowRefState", "PlanControl", "PlanControlState"} <= kinds
    replies = _no_plan_trouble(lsf)
    assert "plan completed" in replies  # the MANDONE at the end
    times = [r["t"] for r in reached]
    print(f"\nactor beside DUNE: {len(reached)} waypoints in {time.monotonic() - t0:.0f} s wall, "
          f"reached at mission s {', '.join(f'{t:.0f}' for t in times)}; "
          f"samples {pv['samples']}, cells {pv['observations']}, replies {replies}")


VOLUME_MISSION = ACTOR_MISSION.replace("cell_size_m = 50.0", """cell_size_m = 50.0
depths_m = [0.5, 2.5, 4.5]""").replace('[[vehicles]]', """[gp]
learning = "online"
[planner]
planner = "greedy"
depth = "yoyo"
[[vehicles]]""")


@pytest.mark.timeout(900)
def test_actor_drives_dune_through_a_volume_mission(dune, tmp_path):
    """A three-layer mission whose every leg is a yo-yo, with DUNE's lauv-simulator-1: its
    EstimatedState depth reaches every Reference's depth within the vertical tolerance (1 m in
    lauv-simulator-1's configuration), the samples fill more than one layer, no plan error."""
    from auvsampler.imc.lsf import read_lsf
    from auvsampler.runs.actor_log import read_log

    name = dune[0]
    pv, out = _actor_beside_dune(dune, tmp_path, VOLUME_MISSION, waypoints=3)
    assert pv["waypoints_reached"] >= 3 and pv["plan_restarts"] == 0
    records = read_log(out / f"agent-{name}.log")
    layers = {r["layer"] for r in records if r["k"] == "sample"}
    assert len(layers) >= 2, layers
    lsf = list(read_lsf(out / f"imc-{name}" / "Data.lsf.gz"))
    assert "plan completed" in _no_plan_trouble(lsf)
    depths_m = [m.depth for m in lsf if isinstance(m, imcpy.EstimatedState)]
    wanted = sorted({round(m.z.value, 2) for m in lsf if isinstance(m, imcpy.Reference)
                     and m.z is not None})
    assert len(wanted) >= 2, wanted
    closest = {z: min(abs(d - z) for d in depths_m) for z in wanted}
    assert max(closest.values()) <= 1.0, closest
    print(f"\nvolume mission beside DUNE: reference depths {wanted} m, closest EstimatedState "
          f"depth off by {', '.join(f'{v:.2f}' for v in closest.values())} m; sample layers "
          f"{sorted(layers)}")


@pytest.mark.timeout(600)
def test_dune_follows_the_depth_of_a_yoyo_leg(dune):
    """An ImcVehicle flies a yo-yo leg with DUNE: every Reference holds its turn depth and
    lauv-simulator-1's EstimatedState depth follows it within DUNE's vertical tolerance."""
    import numpy as np

    from auvsampler.actor.inputs import ActorLink
    from auvsampler.agent.core_types import Waypoint
    from auvsampler.depth_profile import DepthPlan
    from auvsampler.vehicles.imc.vehicle import ImcVehicle

    name, proc, log_path = dune
    track: list[tuple[float, float, float | None]] = []

    class Link(ActorLink):
        def on_position(self, position) -> None:
            ref = self.session.last_reference if self.session is not None else None
            track.append((position.time_s, position.depth_m,
                          None if ref is None else ref.z.value))

    async def body():
        link = Link(LinkConfig("auvsampler-dune-yoyo"), name)
        arrived = asyncio.Event()
        vehicle = ImcVehicle(link, "v", depth_m=0.5, speed_m_s=1.6, max_pitch_deg=15.0,
                             followref_timeout_s=30.0, min_timeout_wall_s=5.0,
                             restart_delay_s=1.0, place=False, place_tolerance_m=10.0,
                             place_timeout_s=30.0, on_arrival=arrived.set,
                             event=lambda *a, **k: None, finishing=lambda: False)
        link.attach(vehicle, None)  # type: ignore[arg-type]
        await link.start()
        try:
            await _announced(link, proc, log_path)
            link.place_vehicle(LAT0, LON0)
            await link.wait_until(lambda: distance_m(link.position.lat_deg,
                                                     link.position.lon_deg, LAT0, LON0) < 10.0,
                                  30.0, what="GpsFix placement")
            lat, lon = displace_deg(LAT0, LON0, 200.0, 0.0)
            vehicle.go_to(Waypoint((0, 1), lat, lon, DepthPlan(0.5, (1.0, 4.0)), 1.6), 0.0)
            await asyncio.wait_for(arrived.wait(), 300.0)
            refs = vehicle.references
            assert len(refs) >= 4 and vehicle.reference_index == len(refs) - 1
            assert distance_m(link.position.lat_deg, link.position.lon_deg, lat, lon) < 20.0
            await vehicle.end_plan()
        finally:
            await link.close()
        return refs

    refs = asyncio.run(body())
    following = [(t, d, z) for t, d, z in track if z is not None]
    depths = np.array([d for _, d, _ in following])
    assert depths.max() > 3.0 and depths[len(depths) // 4:].min() < 2.0
    switches = [(following[k][1], following[k - 1][2]) for k in range(1, len(following))
                if following[k][2] != following[k - 1][2]]
    assert len(switches) >= sum(a[2] != b[2] for a, b in zip(refs, refs[1:], strict=False))
    assert all(abs(d - z) < 2.0 for d, z in switches), switches
    print(f"\nDUNE yo-yo: {len(refs)} References, depths {depths.min():.1f}-{depths.max():.1f} m,"
          f" depth at each turn vs its Reference: "
          f"{', '.join(f'{d:.1f}/{z:.1f}' for d, z in switches)}")


# -- a vehicle that reboots, an actor that dies ----------------------------------------------
PLAN_BACK_WITHIN_S = 30.0
"""A rebooted vehicle, or a resumed actor, runs the FollowReference plan again within this."""


def _events(records: list[dict], since_t: float) -> list[dict]:
    return [r for r in records if r["k"] == "event" and r["t"] >= since_t - 1.0]


def _first(events: list[dict], what: str, after_t: float = -math.inf) -> dict:
    found = [e for e in events if e["what"] == what and e["t"] >= after_t]
    assert found, f"no {what} event after mission second {after_t:.1f}"
    return found[0]


def _sample_gaps(records: list[dict]) -> tuple[list[float], list[tuple[float, float]]]:
    """The logged sample times (checked strictly increasing) and the gaps in them (a sample
    is due every second of vehicle time)."""
    times = [r["t"] for r in records if r["k"] == "sample"]
    assert all(b > a for a, b in zip(times, times[1:], strict=False))
    return times, [(a, b) for a, b in zip(times, times[1:], strict=False) if b - a > 1.5]


def _reached_far(records: list[dict]) -> list[float]:
    return [r["distance_m"] for r in records if r["k"] == "waypoint"
            and r["event"] == "reached" and r["distance_m"] >= 20.0]


@pytest.mark.timeout(900)
def test_actor_drives_on_when_dune_reboots(dune_process, tmp_path):
    """DUNE killed (SIGKILL) in the middle of a mission and started again, as a vehicle that
    loses power and reboots: the actor notices, places the vehicle back, runs the plan again
    within 30 s of the vehicle's return and goes on; no sample is missing but those of the
    downtime, and the log says what happened and when."""
    from auvsampler import default_data_file
    from auvsampler.actor import MissionActor
    from auvsampler.actor.settings import ActorSettings
    from auvsampler.mission.config_parse import load_mission
    from auvsampler.runs.actor_log import read_log
    from auvsampler.vehicles.imc.vehicle import VEHICLE_SILENT_S
    from oceanserver.server import ServerThread
    from oceanserver.sinmod import SinmodField

    name = dune_process.config.vehicle
    mission_file = tmp_path / "mission.toml"
    mission_file.write_text(ACTOR_MISSION.format(name=name))
    ocean = ServerThread(SinmodField.open(default_data_file()), port=0)
    ocean.start()
    out = tmp_path / "run"
    actor = MissionActor(ActorSettings(mission=load_mission(mission_file), vehicle=name,
                                       out_dir=out, ocean_port=ocean.address[1], place=True,
                                       peers=()))
    result: dict = {}

    def run() -> None:
        try:
            result["summary"] = asyncio.run(actor.run_mission())
        except BaseException as exc:  # noqa: BLE001 - reported below
            result["error"] = exc

    def until(what: str, condition, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert thread.is_alive(), result.get("error")
            assert dune_process.proc.poll() is None, f"DUNE exited: see {dune_process.log_path}"
            assert time.monotonic() < deadline, f"{what} not within {timeout_s:.0f} s"
            time.sleep(0.2)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        until("two waypoints", lambda: actor.waypoints_reached >= 2, 400)
        t_kill = actor.mission_time_s
        dune_process.kill()
        time.sleep(VEHICLE_SILENT_S + 3.0)
        reached = actor.waypoints_reached
        dune_process.start()
        until("two waypoints after the reboot", lambda: actor.waypoints_reached >= reached + 2,
              400)
        actor.request_finish("enough waypoints")
        thread.join(60)
    finally:
        ocean.stop()
    assert not thread.is_alive() and "error" not in result, result.get("error")
    pv = result["summary"]["per_vehicle"][name]
    records = read_log(out / f"agent-{name}.log")
    events = _events(records, t_kill)
    story = [e["what"] for e in events if e["what"] in (
        "vehicle_silent", "vehicle_back", "plan_ended", "placed", "plan_restart", "plan_active")]
    assert story[:2] == ["vehicle_silent", "vehicle_back"], story
    back = _first(events, "vehicle_back")
    assert back["away_s"] >= VEHICLE_SILENT_S + 3.0
    # DUNE starts again where it was last placed (its start cell here): placed back only
    # when that is far from where it was
    placed = [e for e in events if e["what"] == "placed" and e["t"] >= back["t"]]
    on_grid = placed[0] if placed else back
    active = _first(events, "plan_active", on_grid["t"])
    assert _first(events, "plan_restart", back["t"])["t"] <= active["t"]
    assert active["t"] - back["t"] < PLAN_BACK_WITHIN_S, (back, active)
    assert pv["plan_restarts"] >= 1 and pv["waypoints_reached"] >= reached + 2
    # one gap in the samples: from the kill until the vehicle is back (on the grid); none is
    # made up for the downtime
    times, gaps = _sample_gaps(records)
    assert len(gaps) == 1, gaps
    (gap_from, gap_to), = gaps
    assert t_kill - 2.0 <= gap_from <= t_kill + 1.0, (gaps, t_kill)
    assert back["t"] - 1.0 <= gap_to <= on_grid["t"] + 2.0, (gaps, back, on_grid)
    assert not _reached_far(records)
    assert pv["qc"]["fail"] == 0
    placed_s = f"{placed[0]['t'] - back['t']:.1f} s after" if placed else "not needed"
    print(f"\nDUNE reboot: silent after {VEHICLE_SILENT_S:.0f} s, back {back['away_s']:.1f} s "
          f"after the last EstimatedState ({back['moved_m']:.0f} m from there), placed back "
          f"{placed_s}, the plan active {active['t'] - back['t']:.1f} s after its return "
          f"(mission s {back['t']:.0f} -> {active['t']:.0f}); samples missing "
          f"{gap_to - gap_from - 1:.0f} s (mission s {gap_from:.0f}-{gap_to:.0f}); plan restarts "
          f"{pv['plan_restarts']}; events {story}")


def _actor_process(name: str, out: Path, ocean_port: int, log: Path, *args: str
                   ) -> subprocess.Popen:
    with open(log, "ab") as f:
        return subprocess.Popen(
            [sys.executable, "-m", "auvsampler", "run", "--vehicle", name, "--ocean",
             f"127.0.0.1:{ocean_port}", "--peers", "none", "--place", "--out", str(out), *args],
            stdout=f, stderr=subprocess.STDOUT)


@pytest.mark.timeout(900)
@pytest.mark.parametrize("away_s", [5.0, 40.0])
def test_a_killed_actor_resumes_beside_dune(dune_process, tmp_path, away_s):
    """`auvsampler run` killed (SIGKILL) while DUNE keeps running, then `--resume`d ``away_s``
    later (40 s: after DUNE's FollowReference timed out, "reference source timed out"): it
    runs the plan again within 30 s of its start, goes on with the mission's numbering, and no
    sample is missing but those of its downtime."""
    from auvsampler import default_data_file
    from auvsampler.runs.actor_log import SampleLogError, read_log
    from oceanserver.server import ServerThread
    from oceanserver.sinmod import SinmodField

    name = dune_process.config.vehicle
    mission_file = tmp_path / "mission.toml"
    mission_file.write_text(ACTOR_MISSION.format(name=name))
    ocean = ServerThread(SinmodField.open(default_data_file()), port=0)
    ocean.start()
    out, actor_log = tmp_path / "run", tmp_path / "actor.log"
    log_path = out / f"agent-{name}.log"

    def reached() -> int:
        try:
            return sum(1 for r in read_log(log_path)
                       if r["k"] == "waypoint" and r["event"] == "reached")
        except SampleLogError:
            return 0

    def until(what: str, proc: subprocess.Popen, condition, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert proc.poll() is None, f"the actor exited: see {actor_log}"
            assert dune_process.proc.poll() is None, f"DUNE exited: see {dune_process.log_path}"
            assert time.monotonic() < deadline, f"{what} not within {timeout_s:.0f} s"
            time.sleep(0.5)

    first = again = None
    try:
        first = _actor_process(name, out, ocean.address[1], actor_log, "--config",
                               str(mission_file))
        until("two waypoints", first, lambda: reached() >= 2, 400)
        first.send_signal(signal.SIGKILL)
        first.wait(10)
        before = read_log(log_path)
        t_kill = max(r["t"] for r in before if "t" in r)
        time.sleep(away_s)
        wall_resume = time.time()
        again = _actor_process(name, out, ocean.address[1], actor_log, "--resume")
        n_before = reached()
        until("two waypoints after the resume", again, lambda: reached() >= n_before + 2, 400)
        again.send_signal(signal.SIGINT)
        assert again.wait(60) == 0, f"see {actor_log}"
    finally:
        for proc in (first, again):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(10)
        ocean.stop()
    summary = json.loads((out / "summary.json").read_text())
    pv = summary["per_vehicle"][name]
    assert summary["resumes"] == 1
    records = read_log(log_path)
    head = records[0]
    resume = next(r for r in records if r["k"] == "resume")
    events = _events(records, resume["t"])
    active = _first(events, "plan_active", resume["t"] - 0.01)  # event times: to the ms
    active_posix = head["mission_start_posix_s"] + active["t"]
    assert active_posix - wall_resume < PLAN_BACK_WITHIN_S, (active, wall_resume)
    times, gaps = _sample_gaps(records)
    assert len(gaps) == 1, gaps
    (gap_from, gap_to), = gaps
    assert t_kill - 2.0 <= gap_from <= t_kill and gap_to <= resume["t"] + 2.0, (
        gaps, t_kill, resume)
    ids = [r["id"] for r in records if r["k"] == "cell"]
    assert len(ids) == len(set(ids)) == pv["observations"]
    assert not _reached_far(records)
    assert pv["qc"]["fail"] == 0 and sum(pv["qc"].values()) == len(times)
    t0 = head["mission_start_posix_s"]
    down_s = resume["vehicle_posix_s"] - (t0 + gap_from)
    print(f"\nactor killed beside DUNE ({away_s:.0f} s away): resumed "
          f"{wall_resume - (t0 + t_kill):.1f} s after its last record; plan active "
          f"{active_posix - wall_resume:.1f} s after the resumed actor started (attempts "
          f"{active['attempts']}); samples missing "
          f"{gap_to - gap_from - 1:.0f} s (mission s {gap_from:.0f}-{gap_to:.0f}, the actor "
          f"away {down_s:.0f} s); plan restarts {pv['plan_restarts']}, qc {pv['qc']}")
