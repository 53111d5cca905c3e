"""Tiny sweeps on an in-process Dask cluster, through the `auvsampler sweep` command."""

from __future__ import annotations

import json
import math
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auvsampler.cli import main

distributed = pytest.importorskip("distributed")

# t(0.975, df) from statistical tables
T975 = {1: 12.706204736174698, 2: 4.302652729749464}

SMALL = """name = "{name}"
duration_h = 0.15

[grid]
nx = 12
ny = 12
cell_size_m = 200.0

[planner]
planner = "greedy"
objective = "variance_reduction"

[communication]
mode = "perfect"

[output]
metrics_interval_s = 60.0
snapshot_interval_s = 600.0

[[vehicles]]
name = "a"
start_cell = [0, 0]

[[vehicles]]
name = "b"
start_cell = [0, 11]
"""


@pytest.fixture
def small(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL.format(name="small"), encoding="utf-8")
    return path


def _sweep(scheduler: str, *args: str) -> int:
    return main(["sweep", *args, "--scheduler", scheduler, "--no-progress"])


def _summaries(out: Path, case: str) -> list[dict]:
    runs = sorted((out / "runs" / case).glob("seed-*"), key=lambda p: int(p.name[5:]))
    return [json.loads((p / "summary.json").read_text()) for p in runs]


def test_sweep_aggregates_resumes_and_reruns_incomplete(scheduler, small, tmp_path, capsys):
    out = tmp_path / "sweep"
    args = [str(small), "--seeds", "3", "--vary", "planner.objective=variance_reduction,"
            "max_temperature", "--out", str(out)]
    assert _sweep(scheduler, *args) == 0
    printed = capsys.readouterr().out
    cases = ["small__planner.objective=variance_reduction",
             "small__planner.objective=max_temperature"]
    doc = json.loads((out / "aggregate.json").read_text())
    assert list(doc["cases"]) == cases
    for case in cases:
        summaries = _summaries(out, case)
        assert [s["seed"] for s in summaries] == [0, 1, 2]
        entry = doc["cases"][case]
        assert entry["n"] == 3
        for key in ("mae_final", "rmse_final", "mae_hotspot_final", "cells_sampled",
                    "mae_time_mean"):
            values = [s[key] for s in summaries]
            mean, sd = statistics.mean(values), statistics.stdev(values)
            half = T975[2] * sd / math.sqrt(3)
            assert entry[f"{key}_mean"] == pytest.approx(mean, rel=1e-12, abs=1e-15)
            assert entry[f"{key}_ci95"] == pytest.approx([mean - half, mean + half],
                                                         rel=1e-9, abs=1e-15)
        assert case in printed
    # noise and launch jitter make the replicates differ
    maes = [s["mae_final"] for s in _summaries(out, cases[0])]
    assert len(set(maes)) == 3
    figure = out / "mae_over_time.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    runs = sorted((out / "runs").glob("*/seed-*"))
    stamps = {p: (p / "summary.json").stat().st_mtime_ns for p in runs}
    assert _sweep(scheduler, *args) == 0
    assert "6 already finished, 0 to run" in capsys.readouterr().out
    assert {p: (p / "summary.json").stat().st_mtime_ns for p in runs} == stamps

    broken = out / "runs" / cases[1] / "seed-2"
    (broken / "summary.json").unlink()
    assert _sweep(scheduler, *args) == 0
    assert "1 to run (1 incomplete, rerun)" in capsys.readouterr().out
    assert json.loads((broken / "summary.json").read_text())["seed"] == 2
    for p in runs:
        if p != broken:
            assert (p / "summary.json").stat().st_mtime_ns == stamps[p]

    # other settings into the same folder are refused, not mixed in
    assert _sweep(scheduler, *args, "--hours", "0.1") == 2
    assert "other settings" in capsys.readouterr().err

    # the aggregation alone, on the folder as it stands
    (out / "aggregate.json").unlink()
    assert main(["sweep", "--aggregate-only", str(out)]) == 0
    again = json.loads((out / "aggregate.json").read_text())
    assert again["cases"] == doc["cases"]  # the rerun seed is the same run again


def test_a_failing_run_is_reported_and_the_others_finish(scheduler, small, tmp_path, capsys):
    missing = tmp_path / "missing.toml"
    missing.write_text(SMALL.format(name="missing") + '\n[data]\nfile = "missing-field.nc"\n',
                       encoding="utf-8")
    out = tmp_path / "sweep"
    code = _sweep(scheduler, str(small), str(missing), "--seeds", "2", "--out", str(out))
    assert code == 2 and not out.exists()  # a missing data file is refused before any run
    assert "missing-field.nc" in capsys.readouterr().err
    broken = tmp_path / "broken.toml"  # 2 km cells: the launch cell (0, 0) is on land
    broken.write_text(SMALL.format(name="broken").replace("cell_size_m = 200.0",
                                                          "cell_size_m = 2000.0"),
                      encoding="utf-8")
    code = _sweep(scheduler, str(small), str(broken), "--seeds", "2", "--hours", "0.05",
                  "--start-jitter-cells", "0", "--out", str(out))
    assert code == 1
    failed = json.loads((out / "failed.json").read_text())
    assert sorted((f["case"], f["seed"]) for f in failed) == [("broken", 0), ("broken", 1)]
    assert all("land" in f["error"] for f in failed)
    assert json.loads((out / "aggregate.json").read_text())["cases"]["small"]["n"] == 2
    assert "2 run(s) failed" in capsys.readouterr().err


def test_without_noise_or_jitter_seeds_are_identical_and_the_user_is_told(
        scheduler, small, tmp_path, capsys):
    out = tmp_path / "sweep"
    assert _sweep(scheduler, str(small), "--seeds", "2", "--hours", "0.05", "--noise-sd-c", "0",
                  "--start-jitter-cells", "0", "--out", str(out)) == 0
    assert "identical runs" in capsys.readouterr().err
    a, b = _summaries(out, "small")
    assert a["mae_final"] == b["mae_final"] and a["cells_sampled"] == b["cells_sampled"]
    entry = json.loads((out / "aggregate.json").read_text())["cases"]["small"]
    assert entry["mae_final_ci95"] == pytest.approx([a["mae_final"]] * 2)


def test_command_line_errors_are_clear(tmp_path, capsys):
    assert main(["sweep", "--seeds", "2", "--out", str(tmp_path)]) == 2
    assert "scenario" in capsys.readouterr().err
    assert main(["sweep", "default", "--seeds", "2"]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["sweep", "default", "--vary", "planner.objective", "--out",
                 str(tmp_path)]) == 2
    assert "KEY=VALUE" in capsys.readouterr().err
    assert main(["sweep", "--aggregate-only", str(tmp_path / "none")]) == 2
    assert "does not exist" in capsys.readouterr().err



def _session_processes(session: int) -> dict[int, bool]:
    """The processes of a session other than its leader, each with whether it ignores SIGINT
    (from /proc)."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == session:
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[3]) != session:
                continue
            status = (entry / "status").read_text().splitlines()
        except OSError:  # ended meanwhile
            continue
        ignored = next(line.split()[1] for line in status if line.startswith("SigIgn:"))
        out[int(entry.name)] = bool(int(ignored, 16) & (1 << (signal.SIGINT - 1)))
    return out


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc (Linux)")
def test_ctrl_c_stops_a_sweep_on_its_own_cluster_in_one_line(tmp_path):
    """Ctrl-C reaches every process of the terminal's group: the cluster's workers ignore it
    (an idle worker printed a traceback), and the sweep itself ends with exit status 130 and
    one line."""
    out = tmp_path / "sweep"
    proc = subprocess.Popen(
        [sys.executable, "-m", "auvsampler", "sweep", "default", "--seeds", "4", "--out",
         str(out), "--workers", "1", "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    first = out / "runs" / "default" / "seed-0" / "config.toml"
    deadline = time.monotonic() + 120
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)  # the cluster is up once a worker writes its first run
    assert first.exists(), proc.communicate(timeout=60)
    workers = _session_processes(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group
    _, err = proc.communicate(timeout=120)
    assert workers and all(workers.values()), workers
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert "interrupted" in err.strip().splitlines()[-1]
