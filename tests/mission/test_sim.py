"""The fast simulator: every shipped scenario runs, runs are deterministic, links behave."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from auvsampler.cli import main
from auvsampler.drive.simulated import run_mission
from auvsampler.mission.scenarios import load_scenario, scenario_names
from auvsampler.runs.reader import RunFolder

SUMMARY_KEYS = {
    "scenario", "data_file", "seed", "vehicles", "sim_seconds", "wall_seconds", "cells_sampled",
    "distance_m", "mae_prior", "mae_final", "rmse_final", "mae_hotspot_final", "mae_time_mean",
    "per_vehicle",
}
VEHICLE_KEYS = {
    "mae_final", "rmse_final", "mae_hotspot_final", "mae_time_mean", "distance_m",
    "cells_sampled", "waypoints_reached", "peer_cells_received", "stop_reason",
}


def small(name: str, hours: float = 0.25, **settings: object):
    mission = load_scenario(name).with_overrides(duration_h=hours)
    for key, value in settings.items():
        mission = mission.with_setting(key.replace("__", "."), value)
    return mission


@pytest.mark.parametrize("name", scenario_names())
def test_every_scenario_runs_and_writes_a_run_folder(name: str, tmp_path: Path) -> None:
    mission = load_scenario(name).with_overrides(duration_h=0.1)
    result = run_mission(mission, tmp_path / "run")
    summary = result.summary
    assert set(summary) >= SUMMARY_KEYS
    assert summary["scenario"] == name and summary["sim_seconds"] == pytest.approx(360.0)
    run = RunFolder.load(tmp_path / "run")
    assert run.summary == json.loads((tmp_path / "run" / "summary.json").read_text())
    assert set(run.vehicles) == {v.name for v in mission.vehicles}
    for vehicle, stats in summary["per_vehicle"].items():
        assert set(stats) >= VEHICLE_KEYS
        assert stats["distance_m"] > 0, vehicle
        # one sample a second while the vehicle drives (it may stop early, saying why)
        rows = run.samples.select("vehicle", vehicle)
        np.testing.assert_allclose(np.diff(rows["time_s"]), 1.0)
        assert rows["time_s"][0] == 0.0 and len(rows) > 100
        assert np.isfinite(rows["value_c"]).all()
    assert 0 < summary["mae_final"] < 1.0 and 0 < summary["mae_prior"] < 1.0
    assert len(run.metrics.select("model", "combined")) >= 1


def test_samples_come_from_the_truth_field(tmp_path: Path) -> None:
    from oceanserver.sinmod import SinmodField

    mission = small("lawnmower", 0.05)
    run_mission(mission, tmp_path / "run")
    run = RunFolder.load(tmp_path / "run")
    field = SinmodField.open(mission.data_path())
    s = run.samples
    expected = field.sample(["temperature"], s["lat_deg"], s["lon_deg"], 0.5,
                            run.truth_time_posix_s).values["temperature"]
    np.testing.assert_allclose(s["value_c"], expected, atol=1e-9)


def test_same_seed_same_run_other_seed_other_noise() -> None:
    a = run_mission(small("default", sensor__noise_sd_c=0.005)).summary
    b = run_mission(small("default", sensor__noise_sd_c=0.005)).summary
    c = run_mission(small("default", sensor__noise_sd_c=0.005).with_overrides(seed=1)).summary
    for key in ("mae_final", "rmse_final", "mae_time_mean", "cells_sampled", "distance_m"):
        assert a[key] == b[key]
    assert a["mae_final"] != c["mae_final"]


def test_a_link_that_drops_everything_equals_no_communication() -> None:
    none = run_mission(small("no-comms", 0.5)).summary
    lossy = run_mission(small("no-comms", 0.5, communication__mode="link",
                              communication__loss_probability=1.0)).summary
    assert lossy["messages_lost"] == lossy["messages_sent"] > 0
    for key in ("mae_final", "rmse_final", "mae_time_mean", "cells_sampled"):
        assert lossy[key] == none[key]
    for name, stats in none["per_vehicle"].items():
        assert lossy["per_vehicle"][name]["mae_final"] == stats["mae_final"]
        assert lossy["per_vehicle"][name]["peer_cells_received"] == 0


def test_communication_shares_cells_between_vehicles() -> None:
    shared = run_mission(small("default", 0.5)).summary
    received = [v["peer_cells_received"] for v in shared["per_vehicle"].values()]
    assert all(r > 0 for r in received)
    own = [v["observations"] for v in shared["per_vehicle"].values()]
    assert received == own[::-1]
    # a perfect link makes each onboard map the fleet's map
    for stats in shared["per_vehicle"].values():
        assert stats["mae_final"] == shared["mae_final"]


def test_lossy_latent_link_delivers_some_later() -> None:
    # short legs, many waypoint events: many messages to lose or delay
    s = run_mission(small("variance-lookahead", 0.5, communication__mode="link",
                          communication__loss_probability=0.5,
                          communication__latency_s=30.0)).summary
    assert 0 < s["messages_lost"] < s["messages_sent"]
    assert any(v["peer_cells_received"] > 0 for v in s["per_vehicle"].values())


def test_sim_command_writes_a_run_folder_and_prints_the_summary(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["sim", "thesis-sim06", "--hours", "0.1", "--seed", "3", "--out", str(out),
                 "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "thesis-sim06" in text and "combined" in text and str(out) in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 3
    # a second run into the same folder is refused, with --overwrite it goes ahead
    assert main(["sim", "thesis-sim06", "--hours", "0.1", "--out", str(out),
                 "--no-progress"]) == 2
    assert "not empty" in capsys.readouterr().err
    assert main(["sim", "thesis-sim06", "--hours", "0.1", "--out", str(out), "--no-progress",
                 "--overwrite"]) == 0


def test_bad_scenario_file_names_the_bad_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[communication]\nloss_probability = 3\n'
                   '[[vehicles]]\nname = "a"\nstart_cell = [0, 0]\n')
    assert main(["sim", str(bad), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "communication.loss_probability" in err and "bad.toml" in err
    assert main(["sim", "no-such-scenario", "--no-progress"]) == 2
    assert "no built-in scenario" in capsys.readouterr().err


def test_missions_longer_than_the_data_hold_the_last_step() -> None:
    mission = small("default", 0.1, truth__sampling="evolving")
    summary = run_mission(mission).summary
    # the embedded field covers 2 hours: 6 minutes from its start need no clamping
    assert summary["sampling_time_clamped"] is False
    late = small("default", 0.1, truth__sampling="evolving", truth__start="2016-01-14T01:58:00")
    assert run_mission(late).summary["sampling_time_clamped"] is True


def test_on_a_terminal_sim_names_each_start_up_stage_before_the_progress_bar(tmp_path: Path):
    """A volume's set-up takes a while: the user reads what it is doing, first thing."""
    import fcntl
    import os
    import pty
    import struct
    import subprocess
    import sys
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # 100 columns
    proc = subprocess.Popen(
        [sys.executable, "-m", "auvsampler", "sim", "volume", "--hours", "0.05", "--out",
         str(tmp_path / "run")], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=slave, cwd=tmp_path)
    os.close(slave)
    chunks = []
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        chunks.append(chunk)
    assert proc.wait(120) == 0
    os.close(master)
    text = b"".join(chunks).decode()
    stages = ["sim volume: reading the mission", "sim volume: opening samples_2016.01.14.nc",
              "sim volume: laying out the 50 x 50 grid in 6 layers: land, prior and truth",
              "sim volume: the pre-mission estimate of the GP's hyperparameters"]
    at = [text.find(s) for s in stages]
    assert -1 not in at and at == sorted(at), text[:600]
    assert at[-1] < text.find("0.0/0.1 h")  # all before the bar's first line
    assert "100%" in text and "0.1/0.1 h" in text  # the bar reaches the mission's end
