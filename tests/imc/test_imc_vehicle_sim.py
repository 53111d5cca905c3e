"""The built-in IMC vehicle and the IMC link, end to end on loopback (ephemeral ports)."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import math
import socket
import threading
import time

import imcpy
import pytest
from imcpy.decorators import Subscribe

from auvsampler import cli
from auvsampler.imc.followref_session import SessionPhase
from auvsampler.imc.link_config import LinkConfig
from auvsampler.imc.lsf import read_lsf
from auvsampler.imc.messages import (
    build_follow_reference_start,
    build_gps_fix,
    displace_deg,
    distance_m,
    wants_next_reference,
)
from auvsampler.imc.vehicle_link import VehicleLink
from auvsampler.vehicle_sim.vehicle import VehicleSim, VehicleSimConfig

ST = imcpy.FollowRefState.StateEnum
PX = imcpy.FollowRefState.ProximityBits
PCS = imcpy.PlanControlState.StateEnum
PC = imcpy.PlanControl.TypeEnum
VS = imcpy.VehicleState.OperationModeEnum
LAT0, LON0 = 63.43, 7.60
K = 50.0
_names = itertools.count()


class RecordingLink(VehicleLink):
    """A test client: records every message from the vehicle."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.log: list[imcpy.Message] = []

    @Subscribe(imcpy.Message)
    def _record(self, msg: imcpy.Message) -> None:
        if msg.src == self.vehicle_id:
            self.log.append(msg)

    def of(self, cls: type) -> list:
        return [m for m in self.log if isinstance(m, cls)]


def run(coro, timeout_s: float = 30.0):
    return asyncio.run(asyncio.wait_for(coro, timeout_s))


@contextlib.asynccontextmanager
async def vehicle_and_link(speed_factor: float = K, lsf_path=None, resend_s: float = 1.0,
                           **sim_kwargs):
    sim = VehicleSim(VehicleSimConfig(imc_port=0, discovery_port=0, announce_ports=(),
                                      speed_factor=speed_factor, **sim_kwargs))
    await sim.start()
    cfg = LinkConfig(f"test-agent-{next(_names)}", imc_port=0, discovery_port=0,
                     announce_ports=(), announce_to=(("127.0.0.1", sim.discovery_port),),
                     heartbeat_period_s=0.2, lsf_path=lsf_path)
    link = RecordingLink(cfg, sim.system_name, reference_resend_s=resend_s)
    await link.start()
    try:
        await link.wait_for_vehicle(10.0)
        yield sim, link
    finally:
        await link.close()
        await sim.close()


async def start_plan(link: RecordingLink, timeout_s: float) -> None:
    link.place_vehicle(LAT0, LON0)
    await link.wait_until(lambda: distance_m(link.position.lat_deg, link.position.lon_deg,
                                             LAT0, LON0) < 1.0, 5.0, what="placement")
    link.start_follow_reference(plan_id="test-plan", timeout_s=timeout_s)
    await link.wait_until(lambda: link.session.phase is SessionPhase.FOLLOWING, 5.0,
                          what="FollowRefState for us")


def test_the_link_calls_from_other_threads_only_while_it_runs():
    """The link's public surface for the vehicle, carrier and actor: calls handed over from
    another thread run on the loop's thread (delayed ones later), coroutines become its tasks,
    peers are found by IMC id, and nothing is scheduled before start or after close."""

    async def body():
        sim = VehicleSim(VehicleSimConfig(imc_port=0, discovery_port=0, announce_ports=()))
        await sim.start()
        link = VehicleLink(LinkConfig(f"test-agent-{next(_names)}", imc_port=0,
                                      discovery_port=0, announce_ports=(),
                                      announce_to=(("127.0.0.1", sim.discovery_port),)),
                           sim.system_name)
        assert link.loop is None and not link.closed
        assert not link.call_threadsafe(print) and not link.run_on_loop(print)
        await link.start()
        loop_thread = threading.get_ident()
        ran: list[tuple[str, int]] = []
        done = asyncio.Event()

        def note(what: str) -> None:
            ran.append((what, threading.get_ident()))
            if what == "later":
                done.set()

        def from_worker() -> int:
            assert link.call_threadsafe(note, "soon")
            assert link.call_later_threadsafe(0.05, note, "later")
            assert link.run_on_loop(lambda: note("on loop"))
            return threading.get_ident()

        assert link.run_on_loop(lambda: note("here"))  # on the loop's thread: at once
        assert ran == [("here", loop_thread)]
        assert await asyncio.to_thread(from_worker) != loop_thread
        await asyncio.wait_for(done.wait(), 5.0)
        assert sorted(ran) == sorted([("here", loop_thread), ("soon", loop_thread),
                                      ("on loop", loop_thread), ("later", loop_thread)])
        task = link.spawn(asyncio.sleep(0, "slept"), "test-task")
        assert await task == "slept"
        await link.wait_for_vehicle(10.0)
        assert link.node_names(sim.imc_id) == [sim.system_name]
        assert link.node_names(0xFFFE) == []
        await link.close()
        await sim.close()
        assert link.closed and link.loop is not None
        assert not link.call_threadsafe(note, "closed")
        assert not link.call_later_threadsafe(0.0, note, "closed")
        assert not link.run_on_loop(lambda: note("closed"))

    run(body())


def test_announce_heartbeat_entities_and_position():
    async def body():
        async with vehicle_and_link() as (sim, link):
            node = link.vehicle
            assert node is not None and node.src == 0x00D1
            assert node.sys_name == "lauv-simulator-1"
            assert [s.ip for s in node.services["imc+udp"]] == ["127.0.0.1"]
            assert any(n.sys_name == link.system_name for n in sim.nodes())
            for actor in (sim, link):
                assert actor._transports["imc"].get_extra_info("sockname")[0] == "127.0.0.1"
            await link.wait_until(lambda: node.t_last_heartbeat is not None, 3.0,
                                  what="vehicle heartbeat")
            sim_view = sim.resolve_node_id(link.imc_id)
            await link.wait_until(lambda: sim_view.t_last_heartbeat is not None, 3.0,
                                  what="agent heartbeat")
            await link.wait_until(lambda: link.vehicle_entities, 3.0, what="EntityList")
            assert "Follow Reference Maneuver" in link.vehicle_entities
            pos = link.position
            assert pos.lat_deg == pytest.approx(41.1850, abs=1e-7)
            assert pos.lon_deg == pytest.approx(-8.7062, abs=1e-7)
            es = link.estimated_state
            assert es.src_ent == link.vehicle_entity("Navigation")
            await link.wait_until(lambda: link.vehicle_clock_rate is not None, 3.0,
                                  what="clock rate estimate")
            assert link.vehicle_clock_rate == pytest.approx(K, rel=0.15)
            vs = link.of(imcpy.VehicleState)[-1]
            assert vs.op_mode == VS.SERVICE
            assert link.of(imcpy.PlanControlState)[-1].state == PCS.READY

    run(body())


def test_gps_fix_places_vehicle_with_offsets_reset():
    async def body():
        async with vehicle_and_link() as (sim, link):
            link.place_vehicle(LAT0, LON0)
            await link.wait_until(
                lambda: distance_m(link.position.lat_deg, link.position.lon_deg, LAT0,
                                   LON0) < 0.01, 3.0, what="placement")
            es = link.estimated_state
            assert (es.x, es.y, es.z) == (0.0, 0.0, 0.0)
            assert math.degrees(es.lat) == pytest.approx(LAT0)

    run(body())


def test_follow_reference_mission_reaches_waypoints_and_mandone_ends_it():
    async def body():
        async with vehicle_and_link() as (sim, link):
            await start_plan(link, timeout_s=120.0)
            names = [type(m).__name__ for m in link.log]
            start = names.index("PlanControl")
            seq = [n for n in names[start - 1:] if n in (
                "PlanControl", "PlanControlState", "VehicleState", "FollowRefState")]
            # one of the orders DUNE produces (its threads race): INITIALIZING, "plan loaded",
            # MANEUVER, WAIT, EXECUTING, "executing"
            assert seq[:6] == ["PlanControlState", "PlanControl", "VehicleState",
                               "FollowRefState", "PlanControlState", "PlanControl"]
            replies = link.of(imcpy.PlanControl)
            assert [r.info for r in replies[:2]] == [
                "plan loaded", "FollowReferenceManeuver: executing maneuver"]
            assert all(r.request_id == link.session.request_id and r.dst == link.imc_id
                       for r in replies[:2])
            first = link.of(imcpy.FollowRefState)[0]
            assert (first.state, first.proximity) == (ST.WAIT, PX.FAR)
            assert (first.control_src, first.control_ent) == (link.imc_id, 2)
            assert link.vehicle_state.op_mode == VS.MANEUVER
            waypoints = [displace_deg(LAT0, LON0, 150, 0), displace_deg(LAT0, LON0, 150, 150),
                         displace_deg(LAT0, LON0, 0, 150)]
            t0 = time.monotonic()
            for lat, lon in waypoints:
                link.send_reference(lat, lon, depth_m=0.0, speed_m_s=1.6)

                def reached(m, lat=lat, lon=lon):
                    return (m.reference is not None and wants_next_reference(m)
                            and math.degrees(m.reference.lat) == pytest.approx(lat)
                            and math.degrees(m.reference.lon) == pytest.approx(lon))

                frs = await link.wait_for(imcpy.FollowRefState, reached, 15.0)
                assert frs.proximity & PX.XY_NEAR
                # the vehicle heads straight for the point, so it is still within 15 m
                vlat, vlon = (math.degrees(v) for v in sim.kinematics.absolute_lat_lon_rad())
                assert distance_m(vlat, vlon, lat, lon) < 15.0
            wall_s = time.monotonic() - t0
            # 450 m at 1.6 m/s is 281 s of vehicle time: about 5.6 s of wall time at K=50
            assert wall_s < 281 / K * 2.5
            link.send_reference(*waypoints[-1], depth_m=0.0, speed_m_s=1.6, final=True)
            await link.wait_until(lambda: link.session.phase is SessionPhase.ENDED, 5.0,
                                  what="plan end")
            assert link.session.outcome == "success"
            assert link.session.info == "plan completed"
            pcs = link.plan_control_state
            assert pcs.state == PCS.READY
            assert pcs.last_outcome == imcpy.PlanControlState.LastPlanOutcomeEnum.SUCCESS
            done = [v for v in link.of(imcpy.VehicleState)
                    if v.flags & imcpy.VehicleState.FlagsBits.MANEUVER_DONE]
            assert done and done[0].op_mode == VS.MANEUVER
            await link.wait_until(lambda: link.vehicle_state.op_mode == VS.SERVICE, 2.0)

    run(body())


def test_timeout_fires_when_references_stop():
    async def body():
        # no re-sending: the vehicle must give up after 20 s of its clock (0.4 s wall)
        async with vehicle_and_link(resend_s=1e6) as (sim, link):
            await start_plan(link, timeout_s=20.0)
            link.send_reference(*displace_deg(LAT0, LON0, 2000, 0), depth_m=0.0, speed_m_s=1.6)
            frs = await link.wait_for(imcpy.FollowRefState, lambda m: m.state == ST.TIMEOUT, 5.0)
            assert frs.control_src == link.imc_id
            await link.wait_until(lambda: link.session.phase is SessionPhase.ENDED, 3.0)
            assert link.session.outcome == "timeout"
            error = "FollowReference maneuver error: reference source timed out"
            assert link.session.info == error
            failures = [r for r in link.of(imcpy.PlanControl) if r.type == PC.FAILURE]
            assert failures and failures[-1].info == error
            assert failures[-1].request_id == link.session.request_id
            assert link.plan_control_state.last_outcome == \
                imcpy.PlanControlState.LastPlanOutcomeEnum.FAILURE
            await link.wait_until(lambda: link.vehicle_state.last_error == error, 2.0)
            assert link.vehicle_state.op_mode == VS.SERVICE

    run(body())


def test_silence_at_the_end_point_fails_like_dune_path_control():
    async def body():
        async with vehicle_and_link(resend_s=1e6) as (sim, link):
            await start_plan(link, timeout_s=600.0)
            link.send_reference(*displace_deg(LAT0, LON0, 40, 0), depth_m=0.0, speed_m_s=1.6)
            # 40 m at 1.6 m/s: near the end (8 m) after 20 s, error 5 s later: 0.5 s wall
            await link.wait_until(lambda: link.session.phase is SessionPhase.ENDED, 5.0)
            error = "Path Control: expected new path control reference"
            assert (link.session.outcome, link.session.info) == ("failure", error)
            modes = [(v.op_mode, v.error_ents) for v in link.of(imcpy.VehicleState)]
            assert (VS.ERROR, "Path Control") in modes
            states = [p.state for p in link.of(imcpy.PlanControlState)]
            assert PCS.BLOCKED in states
            await link.wait_until(lambda: link.plan_control_state.state == PCS.READY, 2.0)

    run(body())


def test_resending_keeps_the_plan_alive_past_the_timeout():
    async def body():
        # K=20: the 30 s timeout is 1.5 s of wall time, so a loaded machine cannot fake it;
        # the link re-sends every 1 s of vehicle time, i.e. every 50 ms of wall time
        async with vehicle_and_link(speed_factor=20.0) as (sim, link):
            await start_plan(link, timeout_s=30.0)
            link.send_reference(*displace_deg(LAT0, LON0, 3000, 0), depth_m=0.0, speed_m_s=1.6)
            await asyncio.sleep(2.5)  # 50 s of vehicle time, beyond the 30 s timeout
            assert link.session.phase is SessionPhase.FOLLOWING
            assert link.of(imcpy.FollowRefState)[-1].state == ST.GOTO
            assert link.reference_resend_wall_s == pytest.approx(1.0 / 20.0, rel=0.2)
            assert link.session.references_sent >= 25

    run(body())


def test_references_from_another_controller_are_ignored():
    async def body():
        async with vehicle_and_link() as (sim, link):
            await start_plan(link, timeout_s=120.0)
            other = RecordingLink(LinkConfig("intruder", imc_port=0, discovery_port=0,
                                             announce_ports=(),
                                             announce_to=(("127.0.0.1", sim.discovery_port),)),
                                  sim.system_name)
            await other.start()
            try:
                await other.wait_for_vehicle(5.0)
                intruder = displace_deg(LAT0, LON0, -500, 0)
                ref = imcpy.Reference()
                ref.lat, ref.lon = (math.radians(v) for v in intruder)
                ref.flags = imcpy.Reference.FlagsBits.LOCATION
                before = sim.references_received
                other.send(other.vehicle, ref)
                await link.wait_until(lambda: sim.references_received > before, 2.0)
                await asyncio.sleep(0.2)
                assert all(m.reference is None or math.degrees(m.reference.lat) !=
                           pytest.approx(intruder[0]) for m in link.of(imcpy.FollowRefState))
                assert sim.kinematics.command.mode == "idle"  # still waiting for our reference
            finally:
                await other.close()

    run(body())


def test_stop_and_rejected_plans():
    async def body():
        async with vehicle_and_link() as (sim, link):
            req = link.stop_plan()
            reply = await link.wait_for(imcpy.PlanControl, lambda m: m.request_id == req, 3.0)
            assert reply.type == PC.FAILURE and reply.info == "no plan is running, request ignored"
            await start_plan(link, timeout_s=120.0)
            link.send_reference(*displace_deg(LAT0, LON0, 1000, 0), depth_m=2.0, speed_m_s=1.5)
            # asked for the running plan, the vehicle answers with it (as DUNE's plan engine)
            get = imcpy.PlanControl()
            get.type, get.op, get.request_id = PC.REQUEST, imcpy.PlanControl.OperationEnum.GET, 55
            link.send(link.vehicle, get)
            reply = await link.wait_for(imcpy.PlanControl, lambda m: m.request_id == 55, 3.0)
            assert reply.type == PC.SUCCESS and isinstance(reply.arg, imcpy.PlanSpecification)
            assert reply.arg.plan_id == "test-plan"
            req = link.stop_plan()
            reply = await link.wait_for(imcpy.PlanControl, lambda m: m.request_id == req, 3.0)
            assert reply.type == PC.SUCCESS
            await link.wait_until(lambda: link.session.phase is SessionPhase.ENDED, 3.0)
            assert link.session.outcome == "stopped"
            # a plan with a maneuver the simulator does not run is refused with a reason
            pc = build_follow_reference_start("goto-plan", link.imc_id, 2, 30.0, request_id=77)
            pc.arg.maneuvers[0].data = imcpy.Goto()
            link.send(link.vehicle, pc)
            reply = await link.wait_for(imcpy.PlanControl, lambda m: m.request_id == 77, 3.0)
            assert reply.type == PC.FAILURE and "Goto" in reply.info
            await link.wait_until(lambda: link.plan_control_state.state == PCS.READY, 2.0)

    run(body())


def test_unannounced_senders_are_dropped_unless_allowed():
    async def body(require: bool) -> float:
        sim = VehicleSim(VehicleSimConfig(imc_port=0, discovery_port=0, announce_ports=(),
                                          require_announce=require))
        await sim.start()
        try:
            fix = build_gps_fix(LAT0, LON0)
            fix.src, fix.dst = 0x4999, sim.imc_id
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.sendto(imcpy.Packet.serialize(fix), ("127.0.0.1", sim.imc_port))
            await asyncio.sleep(0.2)
            return math.degrees(sim.kinematics.origin_lat_rad)
        finally:
            await sim.close()

    assert run(body(True)) == pytest.approx(41.1850)
    assert run(body(False)) == pytest.approx(LAT0)


def test_heavy_work_in_executor_does_not_stall_messages():
    async def body():
        async with vehicle_and_link() as (sim, link):
            before = link.estimated_states_received
            result = await link.run_blocking(lambda: (time.sleep(0.5), 42)[1])
            assert result == 42
            assert link.estimated_states_received - before >= 3  # ~20 Hz kept flowing

    run(body())


def test_lsf_log_records_the_mission(tmp_path):
    path = tmp_path / "Data.lsf.gz"

    async def body():
        async with vehicle_and_link(lsf_path=str(path)) as (sim, link):
            await start_plan(link, timeout_s=60.0)
            link.send_reference(*displace_deg(LAT0, LON0, 50, 0), depth_m=0.0, speed_m_s=1.6)
            await link.wait_for(imcpy.FollowRefState, lambda m: m.state == ST.GOTO, 3.0)
            await asyncio.sleep(0.5)  # a few heartbeats

    run(body())
    names = {type(m).__name__ for m in read_lsf(path)}
    assert {"LoggingControl", "Announce", "Heartbeat", "EstimatedState", "GpsFix",
            "PlanControl", "PlanControlState", "Reference", "FollowRefState"} <= names


def test_config_rejects_non_loopback_and_bad_values():
    with pytest.raises(ValueError, match="allow_remote"):
        LinkConfig("a", host="192.0.2.10")
    with pytest.raises(ValueError, match="allow_remote"):
        LinkConfig("a", announce_to=(("10.1.1.1", 30100),))
    with pytest.raises(ValueError, match="IMC id"):
        LinkConfig("a", imc_id=0xFFFF)
    with pytest.raises(ValueError, match="speed factor"):
        VehicleSimConfig(speed_factor=0.0)
    with pytest.raises(ValueError, match="latitude"):
        VehicleSimConfig(lat_deg=100.0)


def test_cli_runs_for_a_while_and_reports_ports(capsys):
    assert cli.main(["vehicle-sim", "--duration", "0.3", "--port", "0",
                     "--discovery-port", "0", "--speed-factor", "10"]) == 0
    out = capsys.readouterr().out
    assert "vehicle-sim lauv-simulator-1 (IMC 0x00D1) on 127.0.0.1" in out
    assert cli.main(["vehicle-sim", "--lat", "120"]) == 2
    assert "latitude" in capsys.readouterr().err
    assert cli.main(["vehicle-sim", "--speed-factor", "-1"]) == 2
    assert "--speed-factor" in capsys.readouterr().err


def test_run_in_a_thread_and_stop_from_another():
    sim = VehicleSim(VehicleSimConfig(imc_port=0, discovery_port=0, announce_ports=()))
    thread = threading.Thread(target=sim.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 5.0
    while sim.imc_port is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert sim.is_running and sim.imc_port
    sim.stop()
    thread.join(5.0)
    assert not thread.is_alive() and not sim.is_running
