"""RunWriter writes a run folder that RunFolder reads back exactly, and damage is reported."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from auvsampler.grid import MissionGrid
from auvsampler.runs.layout import SAMPLES_FILE, RunFolderError
from auvsampler.runs.reader import RunFolder
from auvsampler.runs.writer import RunWriter


def _grid() -> MissionGrid:
    land = np.zeros((6, 5), bool)
    land[5, 4] = land[4, 4] = True
    return MissionGrid(63.9, 8.6, 6, 5, 500.0, land)


def _write(path, n_samples: int = 50) -> dict:
    grid = _grid()
    rng = np.random.default_rng(1)
    prior = rng.normal(7.0, 0.2, grid.shape)
    truth = rng.normal(7.1, 0.2, grid.shape)
    summary = {"scenario": "unit", "seed": 3, "vehicles": ["auv-a", "auv-b"],
               "mae_final": np.float64(0.0123), "per_vehicle": {"auv-a": {"cells_sampled": 4}}}
    with RunWriter(path) as w:
        w.write_config('[communication]\nmode = "perfect"\n')
        w.write_fields(grid, prior, truth, truth_time_posix_s=1452729600.0)
        for k in range(n_samples):
            v = "auv-a" if k % 2 else "auv-b"
            w.add_sample(k * 1.0, v, 63.9 + k * 1e-6, 8.6 - k * 1e-6, 0.5, k * 1.5, -k * 0.25,
                         k % 6, k % 4, np.float64(7.0 + k / 1000))
        w.add_cell(10.0, "auv-a", "auv-a/0", 1, 2, 7.05, 1e-4, 11)
        w.add_track(0.0, "auv-a", 63.9, 8.6, 0.0, 0.0, 0.5)
        w.add_track(10.0, "auv-a", 63.9001, 8.6001, 5.0, 11.1, 0.5)
        w.add_decision({"time_s": 10.0, "vehicle": "auv-a", "iteration": np.int64(1),
                        "cell": (1, 2), "waypoint": None, "target": "temperature",
                        "stop_reason": None, "planning_time_s": 0.01, "score": np.nan})
        w.add_metrics(10.0, "combined", 0.02, 0.03, 0.05, 0.1, 1, 15.0)
        w.add_metrics(10.0, "auv-a", 0.021, 0.031, 0.051, 0.11, 1, 15.0)
        for t in (0.0, 10.0):
            w.add_snapshot(t, "combined", prior + t, np.full(grid.shape, 0.1))
        w.add_snapshot(10.0, "auv-a", prior, np.full(grid.shape, 0.2))
        w.write_summary(summary)
    return {"grid": grid, "prior": prior, "truth": truth}


def test_round_trip(tmp_path):
    made = _write(tmp_path / "run")
    run = RunFolder.load(tmp_path / "run")
    grid = made["grid"]
    assert run.grid.shape == grid.shape and np.array_equal(run.land, grid.land)
    assert np.isnan(run.truth_c[5, 4]) and np.isnan(run.prior_c[4, 4])
    sea = ~grid.land
    assert np.array_equal(run.prior_c[sea], made["prior"][sea])
    assert np.array_equal(run.truth_c[sea], made["truth"][sea])
    assert run.truth_time_posix_s == 1452729600.0
    assert len(run.samples) == 50
    assert run.samples["value_c"][7] == 7.0 + 7 / 1000  # floats survive exactly
    assert run.samples["lat_deg"][3] == 63.9 + 3e-6
    assert run.samples["ix"].dtype.kind == "i" and run.samples["ix"][7] == 1
    assert list(run.samples.select("vehicle", "auv-a")["time_s"][:2]) == [1.0, 3.0]
    assert run.cells["sample_id"][0] == "auv-a/0" and run.cells["n_samples"][0] == 11
    assert len(run.tracks) == 2 and run.tracks["north_m"][1] == 11.1
    assert run.decisions[0]["cell"] == [1, 2] and run.decisions[0]["score"] is None
    assert run.metrics_for("auv-a")["mae_c"][0] == 0.021
    assert run.models == ["combined", "auv-a"]
    assert run.snapshots.times_s.tolist() == [0.0, 10.0]
    assert run.snapshots.mean_c["combined"].shape == (2, 6, 5)
    assert np.isnan(run.snapshots.mean_c["auv-a"][0]).all()  # no auv-a snapshot at t=0
    t_last, mean_last, sd_last = run.snapshots.last("auv-a")
    assert t_last == 10.0 and np.allclose(sd_last, 0.2)
    assert run.summary["mae_final"] == 0.0123
    assert run.vehicles == ["auv-a", "auv-b"]
    assert run.communication_mode == "perfect"
    assert run.scenario == "unit"


def test_refuses_to_clobber(tmp_path):
    _write(tmp_path / "run")
    with pytest.raises(RunFolderError, match="not empty"):
        RunWriter(tmp_path / "run")
    with RunWriter(tmp_path / "run", overwrite=True) as w:
        w.write_fields(_grid(), np.zeros((6, 5)), np.ones((6, 5)))
    run = RunFolder.load(tmp_path / "run")
    assert len(run.samples) == 0 and run.summary == {} and len(run.snapshots) == 0


def test_append_resumes_a_crashed_run(tmp_path):
    w = RunWriter(tmp_path / "run", flush_interval_s=0.0)
    w.write_fields(_grid(), np.zeros((6, 5)), np.ones((6, 5)))
    w.add_sample(1.0, "auv-a", 63.9, 8.6, 0.5, 0.0, 0.0, 0, 0, 7.0)
    w.add_decision({"time_s": 1.0, "vehicle": "auv-a"})
    w.close()
    with open(tmp_path / "run" / SAMPLES_FILE, "a") as fh:
        fh.write("2.0,auv-a,63.9")  # the crash
    with RunWriter(tmp_path / "run", append=True) as w2:
        assert w2.last_snapshot("combined") is None
        w2.add_sample(3.0, "auv-a", 63.9, 8.6, 0.5, 0.0, 0.0, 0, 0, 7.5)
        w2.add_decision({"time_s": 3.0, "vehicle": "auv-a"})
        w2.add_snapshot(3.0, "combined", np.zeros((6, 5)), np.zeros((6, 5)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "incomplete last line": the cut line is gone
        run = RunFolder.load(tmp_path / "run")
    assert run.samples["time_s"].tolist() == [1.0, 3.0]
    assert [d["time_s"] for d in run.decisions] == [1.0, 3.0]
    with RunWriter(tmp_path / "run", append=True) as w3:
        assert w3.last_snapshot("combined")[0] == 3.0  # earlier snapshots are kept
        w3.add_snapshot(4.0, "combined", np.ones((6, 5)), np.ones((6, 5)))
    assert RunFolder.load(tmp_path / "run").snapshots.times_s.tolist() == [3.0, 4.0]
    with pytest.raises(ValueError, match="not both"):
        RunWriter(tmp_path / "run", append=True, overwrite=True)


def test_rows_reach_disk_before_close(tmp_path):
    w = RunWriter(tmp_path / "run", flush_interval_s=0.0)
    w.write_fields(_grid(), np.zeros((6, 5)), np.ones((6, 5)))
    w.add_sample(1.0, "auv-a", 63.9, 8.6, 0.5, 0.0, 0.0, 0, 0, 7.0)
    # The writer is still open (as in a crashed mission): the row is already readable.
    run = RunFolder.load(tmp_path / "run")
    assert len(run.samples) == 1
    w.close()
    with pytest.raises(RunFolderError, match="closed"):
        w.add_sample(2.0, "auv-a", 63.9, 8.6, 0.5, 0.0, 0.0, 0, 0, 7.0)


def test_snapshots_reach_disk_while_running(tmp_path):
    w = RunWriter(tmp_path / "run", snapshot_interval_s=0.0)
    w.write_fields(_grid(), np.zeros((6, 5)), np.ones((6, 5)))
    w.add_snapshot(60.0, "combined", np.full((6, 5), 7.0), np.full((6, 5), 0.1))
    run = RunFolder.load(tmp_path / "run")  # before close, as after a crash
    assert run.snapshots.times_s.tolist() == [60.0]
    assert w.last_snapshot("combined")[0] == 60.0 and w.last_snapshot("other") is None
    w.close()
    w.close()  # harmless


def test_truncated_last_line_is_dropped(tmp_path):
    _write(tmp_path / "run")
    path = tmp_path / "run" / SAMPLES_FILE
    text = path.read_text()
    path.write_text(text + "50.0,auv-a,63.9,8.6")  # a crash mid-row
    with pytest.warns(RuntimeWarning, match="incomplete last line"):
        run = RunFolder.load(tmp_path / "run")
    assert len(run.samples) == 50
    # A last row cut inside a number (it still parses) is dropped too: no newline, no row.
    path.write_text(text[:-4])
    with pytest.warns(RuntimeWarning):
        run = RunFolder.load(tmp_path / "run")
    assert len(run.samples) == 49


def test_corrupt_middle_line_names_file_and_line(tmp_path):
    _write(tmp_path / "run")
    path = tmp_path / "run" / SAMPLES_FILE
    lines = path.read_text().splitlines(keepends=True)
    lines[3] = "2.0,auv-a,not-a-number,8.6,0.5,0,0,0,0,0,7,1\n"
    path.write_text("".join(lines))
    with pytest.raises(RunFolderError, match=r"samples\.csv: line 4, column lat_deg"):
        RunFolder.load(tmp_path / "run")


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(RunFolderError, match="does not exist"):
        RunFolder.load(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RunFolderError, match="not a run folder: grid.json is missing"):
        RunFolder.load(tmp_path / "empty")
    _write(tmp_path / "run")
    (tmp_path / "run" / "fields.npz").write_bytes(b"garbage")
    with pytest.raises(RunFolderError, match="fields.npz"):
        RunFolder.load(tmp_path / "run")
    _write(tmp_path / "run2")
    (tmp_path / "run2" / "summary.json").write_text("{broken")
    with pytest.raises(RunFolderError, match="summary.json"):
        RunFolder.load(tmp_path / "run2")


def test_bad_input_is_refused(tmp_path):
    with RunWriter(tmp_path / "run") as w:
        with pytest.raises(ValueError, match="prior_c has shape"):
            w.write_fields(_grid(), np.zeros((5, 5)), np.zeros((6, 5)))
        with pytest.raises(ValueError, match="lacks vehicle"):
            w.add_decision({"time_s": 1.0})
        w.add_snapshot(0.0, "combined", np.zeros((6, 5)), np.zeros((6, 5)))
        with pytest.raises(ValueError, match="shape"):
            w.add_snapshot(1.0, "combined", np.zeros((4, 5)), np.zeros((4, 5)))
        with pytest.raises(TypeError):
            w.add_decision({"time_s": 1.0, "vehicle": "a", "obj": object()})


def test_summary_is_strict_json(tmp_path):
    with RunWriter(tmp_path / "run") as w:
        w.write_summary({"mae_final": float("nan"), "vehicles": ("a",)})
    text = (tmp_path / "run" / "summary.json").read_text()
    assert json.loads(text) == {"mae_final": None, "vehicles": ["a"]}
    assert "NaN" not in text


def test_config_that_is_not_toml_is_tolerated(tmp_path):
    _write(tmp_path / "run")
    (tmp_path / "run" / "config.toml").write_text("this is = = not toml")
    run = RunFolder.load(tmp_path / "run")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert run.communication_mode == "unknown"


def _drop_column(path, column: str) -> None:
    rows = [line.split(",") for line in path.read_text().splitlines()]
    j = rows[0].index(column)
    path.write_text("".join(",".join(r[:j] + r[j + 1:]) + "\n" for r in rows))


def test_readers_dispatch_on_the_folder_format_version(tmp_path):
    """grid.json says the layout's version: a folder of this one must have every column, one
    written before versions reads its missing columns as their defaults, a newer one is refused
    with a line saying so."""
    root = tmp_path / "run"
    _write(root)
    grid_file = root / "grid.json"
    doc = json.loads(grid_file.read_text())
    assert doc["format_version"] == 1
    assert RunFolder.load(root).format_version == 1
    _drop_column(root / SAMPLES_FILE, "qc_flag")
    with pytest.raises(RunFolderError, match="samples.csv: header lacks column.s. qc_flag"):
        RunFolder.load(root)
    del doc["format_version"]  # as written before folders carried a version
    grid_file.write_text(json.dumps(doc))
    old = RunFolder.load(root)
    assert old.format_version == 0 and set(old.samples["qc_flag"]) == {2}
    for newer, message in ((2, "written in format 2, newer than this auvsampler reads"),
                           ("1", "format_version must be a whole number")):
        grid_file.write_text(json.dumps({**doc, "format_version": newer}))
        with pytest.raises(RunFolderError, match=message):
            RunFolder.load(root)
