"""A sweep's run folders without their raw samples (`auvsampler sweep --no-samples`).

The same mission is simulated (every table but samples.csv is the same); the folder is 60 % smaller
on a 13 h run, and what reads it says what is missing rather than drawing nothing.
"""

from __future__ import annotations

import json

import pytest
from test_sweep_run import SMALL, _sweep

from auvsampler.cli import main
from auvsampler.drive import run_mission
from auvsampler.mission.scenarios import load_scenario
from auvsampler.runs import NO_RAW_SAMPLES, RunFolder, export_run

distributed = pytest.importorskip("distributed")

TABLES = ("cells.csv", "metrics.csv", "tracks.csv")


def _without_timing(doc: object) -> object:
    """A summary without what measures the machine (wall and planning times)."""
    if isinstance(doc, dict):
        return {k: _without_timing(v) for k, v in doc.items()
                if k != "raw_samples" and not any(w in k for w in ("time", "seconds", "speedup"))}
    return doc


def test_a_sweep_without_samples_simulates_the_same_runs(scheduler, tmp_path, capsys):
    mission = tmp_path / "small.toml"
    mission.write_text(SMALL.format(name="small"), encoding="utf-8")
    full, lean = tmp_path / "full", tmp_path / "lean"
    assert _sweep(scheduler, str(mission), "--seeds", "1", "--out", str(full)) == 0
    assert _sweep(scheduler, str(mission), "--seeds", "1", "--out", str(lean),
                  "--no-samples") == 0
    capsys.readouterr()
    a, b = full / "runs" / "small" / "seed-0", lean / "runs" / "small" / "seed-0"
    assert (a / "samples.csv").exists() and (a / "samples.nc").exists()
    assert not (b / "samples.csv").exists() and not (b / "samples.nc").exists()
    assert (b / "map.nc").exists()
    for name in TABLES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert sb["raw_samples"] is False and "raw_samples" not in sa
    assert _without_timing(sa) == _without_timing(sb)
    assert json.loads((lean / "sweep.json").read_text())["options"]["raw_samples"] is False
    run = RunFolder.load(b)
    assert not run.raw_samples and len(run.samples) == 0
    assert RunFolder.load(a).raw_samples


def test_figures_of_the_samples_say_why_they_are_missing(scheduler, tmp_path, capsys):
    mission = tmp_path / "small.toml"
    mission.write_text(SMALL.format(name="small"), encoding="utf-8")
    out = tmp_path / "lean"
    assert _sweep(scheduler, str(mission), "--seeds", "1", "--out", str(out),
                  "--no-samples") == 0
    run_dir = out / "runs" / "small" / "seed-0"
    capsys.readouterr()
    assert main(["plot", str(run_dir)]) == 0
    captured = capsys.readouterr()
    assert "prediction.png" in captured.out and "metrics.png" in captured.out
    assert f"skipped samples: {NO_RAW_SAMPLES}" in captured.err
    assert f"skipped measured: {NO_RAW_SAMPLES}" in captured.err
    assert main(["report", str(run_dir)]) == 0
    assert "not written" in (run_dir / "report.html").read_text(encoding="utf-8")
    assert export_run(run_dir) == [run_dir / "map.nc"]


def test_a_run_without_samples_over_a_full_folder_leaves_none_of_them(tmp_path):
    mission = load_scenario("default").with_overrides(duration_h=0.1)
    out = tmp_path / "run"
    run_mission(mission, out)
    assert (out / "samples.csv").exists() and (out / "samples.nc").exists()
    run_mission(mission, out, overwrite=True, raw_samples=False)
    assert not (out / "samples.csv").exists() and not (out / "samples.nc").exists()
    assert not RunFolder.load(out).raw_samples
    run_mission(mission, out, overwrite=True)
    assert (out / "samples.csv").exists() and (out / "samples.nc").exists()
    assert RunFolder.load(out).raw_samples


def test_a_sweep_that_wants_the_samples_refuses_runs_without_them(scheduler, tmp_path, capsys):
    mission = tmp_path / "small.toml"
    mission.write_text(SMALL.format(name="small"), encoding="utf-8")
    out = tmp_path / "sweep"
    args = [str(mission), "--seeds", "1", "--out", str(out)]
    assert _sweep(scheduler, *args, "--no-samples") == 0
    capsys.readouterr()
    assert _sweep(scheduler, *args) == 2
    assert "written without its raw samples" in capsys.readouterr().err
    assert _sweep(scheduler, *args, "--rerun-changed") == 0
    run_dir = out / "runs" / "small" / "seed-0"
    assert (run_dir / "samples.csv").exists() and RunFolder.load(run_dir).raw_samples
    # runs with their samples satisfy a sweep that does not want them
    assert _sweep(scheduler, *args, "--no-samples") == 0
    assert "1 already finished, 0 to run" in capsys.readouterr().out
