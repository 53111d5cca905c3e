"""`auvsampler run` from the command line: errors, a short mission, resume, Ctrl-C."""

from __future__ import annotations

import asyncio
import gzip
import json
import os
import signal
import socket
import threading
import time

import pytest

from auvsampler import cli, default_data_file
from auvsampler.cache import CACHE_ENV
from auvsampler.gp.online import FIRST_REFIT_CELLS
from auvsampler.imc.imc_spec import IMC_XML_ENV
from auvsampler.imc.lsf import read_lsf
from auvsampler.runs.actor_log import read_log
from auvsampler.runs.reader import RunFolder
from auvsampler.vehicle_sim.vehicle import VehicleSim, VehicleSimConfig
from oceanserver.server import ServerThread
from oceanserver.sinmod import SinmodField

NAME = "lauv-simulator-1"
MISSION = """
name = "cli"
duration_h = 1.0
[grid]
nx = 16
ny = 16
cell_size_m = 100.0
[output]
metrics_interval_s = 60.0
[[vehicles]]
name = "lauv-simulator-1"
start_cell = [0, 0]
"""


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def world(tmp_path, request):
    """An ocean server and a vehicle-sim (100x) that announces to a fixed actor port (the
    vehicle-sim's settings from an indirect parameter)."""
    ocean = ServerThread(SinmodField.open(default_data_file()), port=0)
    ocean.start()
    disc = _free_udp_port()
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    sim = VehicleSim(VehicleSimConfig(name=NAME, imc_port=0, discovery_port=0,
                                      announce_ports=(), announce_to=(("127.0.0.1", disc),),
                                      announce_period_s=1.0, speed_factor=100.0,
                                      **getattr(request, "param", {})))
    asyncio.run_coroutine_threadsafe(sim.start(), loop).result(10)
    mission = tmp_path / "mission.toml"
    mission.write_text(MISSION)
    args = ["run", "--vehicle", NAME, "--config", str(mission), "--ocean",
            f"127.0.0.1:{ocean.address[1]}", "--peers", "none", "--place", "--imc-port", "0",
            "--discovery-port", str(disc), "--announce-to", f"127.0.0.1:{sim.discovery_port}"]
    try:
        yield args
    finally:
        asyncio.run_coroutine_threadsafe(sim.close(), loop).result(10)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(10)
        loop.close()
        ocean.stop()


def test_bad_arguments_are_named(tmp_path, capsys):
    assert cli.main(["run"]) == 2
    assert "--vehicle" in capsys.readouterr().err
    assert cli.main(["run", "--vehicle", "nobody", "--out", str(tmp_path / "a")]) == 2
    assert "no vehicle 'nobody'" in capsys.readouterr().err
    assert cli.main(["run", "--vehicle", NAME, "--resume", "--out", str(tmp_path / "b")]) == 2
    assert "nothing to resume" in capsys.readouterr().err
    assert cli.main(["run", "--vehicle", NAME, "--hours", "-1"]) == 2
    assert "--hours: expected a finite number > 0" in capsys.readouterr().err
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "x.txt").write_text("x")
    assert cli.main(["run", "--vehicle", NAME, "--config", "default", "--out", str(taken),
                     "--imc-port", "0", "--discovery-port", "0"]) == 2
    assert "is not empty" in capsys.readouterr().err


def test_a_short_mission_then_more_of_it_resumed(world, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main([*world, "--hours", "0.05", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "run folder:" in printed and "plan restarts 0" in printed
    first = json.loads((out / "summary.json").read_text())
    assert first["sim_seconds"] == 180.0 and first["resumes"] == 0
    # the CF netCDF files, written in a child process at the end
    import netCDF4

    with netCDF4.Dataset(out / "samples.nc") as nc:
        assert nc.dimensions["obs"].size == first["per_vehicle"][NAME]["samples"]
        assert list(nc["vehicle"][:]) == [NAME]
    with netCDF4.Dataset(out / "map.nc") as nc:
        assert nc["estimate"].comment.startswith(f"the onboard map of {NAME}")
    # the IMC log folder in DUNE's layout: gzipped at the end, with its IMC.xml
    imc = out / f"imc-{NAME}"
    assert sorted(p.name for p in imc.iterdir()) == ["Data.lsf.gz", "IMC.xml.gz"]
    assert len(list(read_lsf(imc / "Data.lsf.gz"))) > 10
    # as if the actor had been killed: a plain Data.lsf, no IMC.xml; the resume completes it
    (imc / "Data.lsf").write_bytes(gzip.decompress((imc / "Data.lsf.gz").read_bytes()))
    (imc / "Data.lsf.gz").unlink()
    (imc / "IMC.xml.gz").unlink()
    # carry on the same mission to 0.3 h (mission time is vehicle time: the seconds between
    # the two runs count, 100 a wall second here): numbering and counts go on
    assert cli.main([*world, "--resume", "--hours", "0.3", "--out", str(out)]) == 0
    second = json.loads((out / "summary.json").read_text())
    assert second["sim_seconds"] == 1080.0 and second["resumes"] == 1
    with netCDF4.Dataset(out / "samples.nc") as nc:  # written again, the whole mission
        assert nc.dimensions["obs"].size == second["per_vehicle"][NAME]["samples"]
    pv1, pv2 = first["per_vehicle"][NAME], second["per_vehicle"][NAME]
    assert pv2["samples"] > pv1["samples"] and pv2["observations"] > pv1["observations"]
    assert pv2["waypoints_reached"] >= pv1["waypoints_reached"]
    for folder in (imc, out / f"imc-{NAME}-resume1"):
        assert sorted(p.name for p in folder.iterdir()) == ["Data.lsf.gz", "IMC.xml.gz"]
    records = read_log(out / f"agent-{NAME}.log")
    assert [r["k"] for r in records].count("resume") == 1
    ids = [r["id"] for r in records if r["k"] == "cell"]
    assert len(ids) == len(set(ids)) == pv2["observations"]
    run = RunFolder.load(out)
    assert len(run.samples) == pv2["samples"]
    # quality control went on from the log: its counts are the whole mission's, and a
    # vehicle waiting at rest for its plan after the resume is no stuck sensor
    assert sum(pv2["qc"].values()) == len(run.samples) and pv2["qc"]["fail"] == 0
    assert run.metrics_for(NAME)["time_s"].max() == 1080.0


def test_offline_the_log_folder_waits_for_neptus_log(world, tmp_path, capsys, caplog,
                                                    monkeypatch, stand_in_imc_xml):
    """No IMC.xml to be had: the mission runs all the same, and a warning says how to add it."""
    monkeypatch.delenv(IMC_XML_ENV)
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setenv("PIP_INDEX_URL", "http://127.0.0.1:9/simple/")  # nothing listens there
    out = tmp_path / "run"
    assert cli.main([*world, "--hours", "0.05", "--out", str(out)]) == 0
    imc = out / f"imc-{NAME}"
    assert sorted(p.name for p in imc.iterdir()) == ["Data.lsf.gz"]
    warnings = [r.getMessage() for r in caplog.records if "IMC.xml.gz" in r.getMessage()]
    assert len(warnings) == 1 and f"auvsampler neptus-log {out}" in warnings[0], warnings
    assert "cannot download" in warnings[0]
    capsys.readouterr()
    assert cli.main(["neptus-log", str(out), "--imc-xml", str(stand_in_imc_xml)]) == 0
    assert sorted(p.name for p in imc.iterdir()) == ["Data.lsf.gz", "IMC.xml.gz"]


LEARNING_SWEEP = MISSION.replace("[output]", """[gp]
kernel = "matern32"
learning = "online"
amplitude = "model-spread"
[planner]
planner = "sweep"
transect_axis = "auto"
spacing_exponent = 0.0
step_cells = 0
[output]""")


def test_the_default_method_drives_a_real_vehicle_link(world, tmp_path, capsys):
    """The learning GP and the sweep planner of the default, beside the built-in IMC vehicle."""
    mission = tmp_path / "learning-sweep.toml"
    mission.write_text(LEARNING_SWEEP)
    args = list(world)
    args[args.index("--config") + 1] = str(mission)
    out = tmp_path / "run"
    assert cli.main([*args, "--hours", "0.7", "--out", str(out)]) == 0
    capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    vehicle = summary["per_vehicle"][NAME]
    # the budget (0.7 h at the vehicle's speed) pays for about 30 cells: enough for a refit
    assert vehicle["waypoints_reached"] >= 3 and vehicle["observations"] >= FIRST_REFIT_CELLS
    assert summary["gp"]["learning"] == "online" and summary["gp"]["refits"]
    assert summary["mae_final"] < summary["mae_prior"]
    assert vehicle["plan_restarts"] == 0


def test_ctrl_c_ends_the_mission_cleanly(world, tmp_path, capsys):
    out = tmp_path / "run"
    log = out / f"agent-{NAME}.log"

    def interrupt() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if log.exists() and '"k":"waypoint"' in log.read_text():
                time.sleep(0.5)
                os.kill(os.getpid(), signal.SIGINT)
                return
            time.sleep(0.05)

    threading.Thread(target=interrupt, daemon=True).start()
    assert cli.main([*world, "--hours", "1", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["per_vehicle"][NAME]["stop_reason"] == "interrupted (SIGINT)"
    assert 0 < summary["sim_seconds"] < 3600
    assert read_log(log)[-1]["k"] == "end"
    capsys.readouterr()


@pytest.mark.parametrize("after_s", [0.3, 2.0])
def test_ctrl_c_during_the_start_up_ends_the_run_in_one_line(tmp_path, after_s):
    """Ctrl-C while the command starts (its imports, the mission laid out in its child process,
    the wait for the vehicle): exit status 130, one line, no traceback, no process left."""
    import subprocess
    import sys

    disc, imc = _free_udp_port(), _free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "auvsampler", "run", "--vehicle", NAME, "--out",
         str(tmp_path / "run"), "--discovery-port", str(disc), "--imc-port", str(imc)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(after_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    # 130, or ended by the signal itself (Python does so when Ctrl-C came during an import):
    # a shell reports both as 130
    assert proc.returncode in (130, -signal.SIGINT), err
    assert "Traceback" not in err
    assert "interrupted" in err.strip().splitlines()[-1]


def _option(argv: list[str], name: str, value: str) -> list[str]:
    """``argv`` with option ``name`` set to ``value``."""
    k = argv.index(name)
    return [*argv[:k + 1], value, *argv[k + 2:]]


@pytest.mark.parametrize("world", [{"lat_deg": 41.1, "lon_deg": -8.7}], indirect=True,
                         ids=["at-porto"])  # 2 700 km from the grid
def test_a_vehicle_far_from_the_grid_is_not_driven_and_it_is_said(world, tmp_path, capsys):
    argv = [a for a in world if a != "--place"]
    assert cli.main([*argv, "--hours", "0.05", "--out", str(tmp_path / "far")]) == 1
    err = capsys.readouterr().err
    assert "the mission was not begun: lauv-simulator-1 is at 41.10000, -8.70000" in err
    assert "km from the mission grid" in err and "add --place" in err


def test_an_ocean_server_that_never_answers_is_said_and_its_points_counted(world, tmp_path,
                                                                           capsys):
    silent = _free_udp_port()  # no TCP server listens there
    argv = _option(world, "--ocean", f"127.0.0.1:{silent}")
    out = tmp_path / "silent"
    assert cli.main([*argv, "--hours", "0.05", "--out", str(out)]) == 1
    captured = capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["per_vehicle"][NAME]["samples"] == 0
    missed = summary["ocean_samples_missing"]
    assert missed >= 100  # a sample a second of the 180 s, less the start
    assert f"ocean samples missed {missed:,}" in captured.out
    assert (f"no sample was taken: the ocean server at 127.0.0.1:{silent} never answered "
            f"({missed:,} points missed)") in captured.err


def test_a_second_actor_of_the_same_vehicle_does_not_begin(world, tmp_path, capsys):
    first_disc = world[world.index("--discovery-port") + 1]
    second_disc = str(_free_udp_port())
    first = [*world, "--announce-to", f"127.0.0.1:{second_disc}", "--hours", "0.3",
             "--out", str(tmp_path / "first")]
    second = [*_option(world, "--discovery-port", second_disc), "--announce-to",
              f"127.0.0.1:{first_disc}", "--hours", "0.3", "--out", str(tmp_path / "second")]
    codes: list[int] = []
    driving = threading.Thread(target=lambda: codes.append(cli.main(first)))
    driving.start()
    try:
        deadline = time.monotonic() + 60
        while not (tmp_path / "first" / f"agent-{NAME}.log").exists():
            assert time.monotonic() < deadline, "the first actor did not start"
            time.sleep(0.1)
        time.sleep(3.0)  # it has announced itself and listened
        assert cli.main(second) == 1
        err = capsys.readouterr().err
        assert (f"the mission was not begun: another `auvsampler run --vehicle {NAME}`"
                in err and f"already drives {NAME}" in err)
    finally:
        driving.join(120)
    assert codes == [0]
    summary = json.loads((tmp_path / "first" / "summary.json").read_text())
    assert summary["per_vehicle"][NAME]["plan_restarts"] == 0
    ended = [r for r in read_log(tmp_path / "first" / f"agent-{NAME}.log")
             if r["k"] == "event" and r["what"] == "plan_ended"]
    assert not ended  # the second never started a plan on the vehicle
