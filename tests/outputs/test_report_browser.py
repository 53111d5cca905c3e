"""The HTML report as a browser shows it: a headless Chromium screenshot of the page.

Skips only when no Chromium is installed (CI installs Debian's ``chromium``, see ``.ci/run``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from demo_run import write_demo_run
from PIL import Image

from auvsampler.cli import main

WIDTH_PX, HEIGHT_PX = 1280, 2000
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _browser() -> str | None:
    return next((path for name in BROWSERS if (path := shutil.which(name))), None)


def _screenshot(browser: str, page: Path, out: Path) -> np.ndarray:
    with tempfile.TemporaryDirectory() as profile:
        res = subprocess.run(
            [browser, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--hide-scrollbars", f"--user-data-dir={profile}", f"--screenshot={out}",
             f"--window-size={WIDTH_PX},{HEIGHT_PX}", page.resolve().as_uri()],
            capture_output=True, text=True, timeout=120, env=dict(os.environ, HOME=profile))
    assert out.exists(), f"no screenshot: {res.returncode} {res.stderr[-2000:]}"
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size == (WIDTH_PX, HEIGHT_PX)
        return np.asarray(im.convert("RGB"), dtype=float) / 255.0


def _saturated_fraction(rgb: np.ndarray) -> float:
    """Share of pixels with a strong colour (the figures' colour maps; text and tables are grey)."""
    top, low = rgb.max(axis=2), rgb.min(axis=2)
    saturation = np.where(top > 0, (top - low) / np.maximum(top, 1e-9), 0.0)
    return float(np.mean(saturation > 0.35))


@pytest.mark.skipif(_browser() is None, reason="no Chromium binary (apt-get install chromium)")
def test_report_renders_in_a_headless_browser(tmp_path):
    run_dir = write_demo_run(tmp_path / "demo", n_snapshots=2)
    page = tmp_path / "report.html"
    assert main(["report", str(run_dir), "--out", str(page), "--dpi", "60"]) == 0
    text = page.read_text(encoding="utf-8")
    bare = tmp_path / "no-figures.html"
    bare.write_text(re.sub(r"<figure.*?</figure>", "", text, flags=re.S), encoding="utf-8")

    browser = _browser()
    assert browser is not None
    shot = _screenshot(browser, page, tmp_path / "report.png")
    blank = _screenshot(browser, bare, tmp_path / "no-figures.png")

    assert shot.std() > 0.05, "the screenshot is one colour"
    ink = np.mean(shot.min(axis=2) < 0.5)  # dark pixels: text, borders, figures
    assert ink > 0.01, f"almost nothing drawn ({ink:.4f} dark)"
    with_figures, without = _saturated_fraction(shot), _saturated_fraction(blank)
    assert without < 0.002, f"tables alone should be grey, {without:.4f} coloured"
    assert with_figures > 0.02, f"the figures are not on the page ({with_figures:.4f} coloured)"
    # the page starts with its title and tables: dark text in the top band
    assert np.mean(shot[:200].min(axis=2) < 0.5) > 0.002
