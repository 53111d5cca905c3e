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
import math
import os
import subprocess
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


@pytest.fixture
def dune(tmp_path):
    exe = _executable()
    if not _only_loopback() and os.environ.get("AUVSAMPLER_DUNE_ALLOW_NETWORK") != "1":
        pytest.skip("DUNE test needs a loopback-only network namespace (see module docstring)")
    etc = _etc_dir(exe)
    base = os.environ.get("AUVSAMPLER_DUNE_CONFIG", DEFAULT_BASE)
    if not (etc / f"{base}.ini").is_file():
        pytest.skip(f"DUNE config {etc / base}.ini not found")
    config = write_dune_config(etc, tmp_path / "etc", base=base)
    log = open(tmp_path / "dune.log", "wb")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(config.command(exe), cwd=tmp_path, stdout=log,
                            stderr=subprocess.STDOUT)
    try:
        yield config.vehicle, proc, tmp_path / "dune.log"
    finally:
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        log.close()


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
            vehicle.go_to(Waypoint((0, 1), lat, lon, 0.5, 1.6, yoyo_m=(1.0, 4.0)), 0.0)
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
