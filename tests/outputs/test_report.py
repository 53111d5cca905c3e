"""The HTML report is one self-contained page holding the run's numbers and figures."""

from __future__ import annotations

import base64
import io
import re
from pathlib import Path

import pytest
from demo_run import write_demo_run
from PIL import Image

from auvsampler.analysis.report import format_value
from auvsampler.cli import main
from auvsampler.runs.reader import RunFolder


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> tuple[Path, str]:
    run_dir = write_demo_run(tmp_path_factory.mktemp("runs") / "demo", n_snapshots=3,
                             scenario="fjord <east>")
    assert main(["report", str(run_dir), "--dpi", "50"]) == 0
    return run_dir, (run_dir / "report.html").read_text(encoding="utf-8")


def test_report_is_self_contained(report):
    _, page = report
    assert page.startswith("<!DOCTYPE html>")
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page)
    assert "url(" not in page and "<script" not in page and "<link" not in page
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(images) == 9
    for data in images:
        with Image.open(io.BytesIO(base64.b64decode(data))) as im:
            assert im.format == "PNG" and min(im.size) > 200


def test_report_holds_the_summary_numbers(report):
    run_dir, page = report
    summary = RunFolder.load(run_dir).summary
    for key in ("mae_prior", "mae_final", "rmse_final", "mae_hotspot_final", "mae_time_mean"):
        assert f">{summary[key]:.5f}<" in page, key
    assert f">{summary['cells_sampled']}<" in page
    for name, stats in summary["per_vehicle"].items():
        assert f">{name}<" in page
        assert f">{stats['mae_final']:.5f}<" in page
        assert f">{stats['distance_m']:,.0f}<" in page


def test_report_escapes_and_shows_the_config(report):
    _, page = report
    assert "fjord &lt;east&gt;" in page and "fjord <east>" not in page
    assert 'mode = &quot;perfect&quot;' in page


def test_report_out_option_and_bad_folder(tmp_path, capsys):
    run_dir = write_demo_run(tmp_path / "r", nx=6, ny=5, n_snapshots=2, legs=2)
    out = tmp_path / "deep" / "page.html"
    assert main(["report", str(run_dir), "--out", str(out), "--dpi", "40"]) == 0
    assert out.stat().st_size > 20_000
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "grid.json is missing" in capsys.readouterr().err


def test_report_speaks_in_words_and_shows_a_compact_config(report):
    _, page = report
    headers = re.findall(r"<th[^>]*>([^<]*)</th>", page)
    raw = [h for h in headers if re.fullmatch(r"[a-z0-9]+(_[a-z0-9]+)+", h)]
    assert not raw, raw  # no key_names_as_labels
    assert format_value("speedup_vs_real_time", 5237.2) == "5,237 x"  # a factor, as in sim
    config = page.split("<h2>Configuration (config.toml)</h2>", 1)[1]
    assert not re.search(r"=\s*\[\s*$", config, flags=re.M)  # arrays on one line
    lines = config.splitlines()
    for k, line in enumerate(lines[:-1]):
        if line.startswith("[") and not line.startswith("[["):
            assert lines[k + 1].strip() and not lines[k + 1].startswith("["), line  # no empty


def test_a_learning_gp_shows_learned_values_in_words_and_not_the_unused_defaults(tmp_path,
                                                                                 capsys):
    """The default scenario learns its hyperparameters: the fixed [gp] values are not used."""
    run_dir = tmp_path / "sim"
    assert main(["sim", "--hours", "0.2", "--no-progress", "--out", str(run_dir)]) == 0
    assert main(["report", str(run_dir), "--dpi", "30"]) == 0
    capsys.readouterr()
    page = (run_dir / "report.html").read_text(encoding="utf-8")
    rows = re.findall(r'<tr><th title="(gp\.[^"]*)">([^<]*)</th>', page)
    keys = [k for k, _ in rows]
    assert "gp.variance_c2" not in keys and "gp.range_m" not in keys  # unused fixed defaults
    assert keys.index("gp.learned.variance_c2") < keys.index("gp.premission.variance_c2")
    labels = dict(rows)
    assert labels["gp.learned.range_m"] == "GP practical range, learned [m]"
    assert not re.search(r"(variance_c2|range_m|noise_var_c2):", page)  # no raw key dumps
