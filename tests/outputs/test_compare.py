"""`compare` reports each run's summary numbers, and fills gaps from the run's metrics."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from demo_run import write_demo_run
from PIL import Image

from auvsampler.analysis.compare import comparison_row, format_table
from auvsampler.cli import main
from auvsampler.mission.metrics import time_mean
from auvsampler.runs.layout import SUMMARY_FILE
from auvsampler.runs.reader import RunFolder

SUMMARY_KEYS = {
    "mae_prior_c": "mae_prior",
    "mae_final_c": "mae_final",
    "rmse_final_c": "rmse_final",
    "mae_hotspot_final_c": "mae_hotspot_final",
    "mae_time_mean_c": "mae_time_mean",
    "cells_sampled": "cells_sampled",
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("runs")
    return [
        write_demo_run(root / "with-comm", nx=8, ny=7, legs=4, n_snapshots=3),
        write_demo_run(root / "no-comm", nx=8, ny=7, legs=5, n_snapshots=4, seed=2,
                       communication="none", vehicles=("a", "b", "c"), scenario="silent"),
    ]


def test_table_numbers_equal_the_summaries(runs, tmp_path, capsys):
    js = tmp_path / "rows.json"
    png = tmp_path / "mae.png"
    assert main(["compare", *map(str, runs), "--json", str(js), "--plot", str(png)]) == 0
    table = capsys.readouterr().out
    rows = json.loads(js.read_text())
    assert [r["run"] for r in rows] == ["with-comm", "no-comm"]
    for path, row in zip(runs, rows, strict=True):
        summary = RunFolder.load(path).summary
        for col, key in SUMMARY_KEYS.items():
            assert row[col] == summary[key], col
            if col != "cells_sampled":
                assert f"{summary[key]:.5f}" in table
        assert row["hours"] == summary["sim_seconds"] / 3600.0
        assert row["vehicles"] == len(summary["vehicles"])
    assert [r["communication"] for r in rows] == ["perfect", "none"]
    assert "silent" in table and "none" in table
    with Image.open(png) as im:
        assert im.format == "PNG" and im.size[0] > 500


def test_missing_summary_is_filled_from_metrics(runs, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(runs[0], copy)
    (copy / SUMMARY_FILE).unlink()
    (copy / "config.toml").write_text("seed = 1\n")  # no [communication] table
    run = RunFolder.load(copy)
    row = comparison_row(run)
    combined = run.metrics_for("combined")
    assert row["mae_final_c"] == combined["mae_c"][-1]
    assert row["rmse_final_c"] == combined["rmse_c"][-1]
    assert row["mae_time_mean_c"] == pytest.approx(time_mean(combined["time_s"],
                                                             combined["mae_c"]))
    assert row["cells_sampled"] == len(set(zip(run.cells["ix"], run.cells["iy"], strict=True)))
    assert row["communication"] == "unknown"
    assert row["hours"] == pytest.approx(run.duration_s / 3600.0)
    assert not math.isnan(row["mae_prior_c"])


def test_format_table_marks_missing_values():
    text = format_table([{"run": "r1", "scenario": "s", "vehicles": 1, "communication": "none",
                          "hours": 1.5, "cells_sampled": None, "mae_final_c": float("nan")}])
    header, rule, line = text.splitlines()
    assert "MAE [\N{DEGREE SIGN}C]" in header and set(rule) <= {"-", " "}
    assert "1.50" in line and " - " in line + " "


def test_compare_refuses_a_bad_folder(runs, tmp_path, capsys):
    assert main(["compare", str(runs[0]), str(tmp_path / "nope")]) == 2
    assert "nope does not exist" in capsys.readouterr().err


def test_a_sweep_seed_folder_is_labelled_with_its_case(tmp_path, capsys):
    """`runs/<case>/seed-<k>` folders are all named seed-<k>: the case tells them apart."""
    run = write_demo_run(tmp_path / "runs" / "thesis-sim05" / "seed-0", nx=8, ny=7, legs=3,
                         n_snapshots=2)
    js = tmp_path / "rows.json"
    assert main(["compare", str(run), "--json", str(js)]) == 0
    capsys.readouterr()
    assert [r["run"] for r in json.loads(js.read_text())] == ["thesis-sim05/seed-0"]
