"""``[data] interpolation``: the mission reads its file (prior, truth, samples) bilinearly by
default or with the cubic stencil, and says which in its config."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from auvsampler.cli import main as cli_main
from auvsampler.drive.simulated import run_mission
from auvsampler.mission.assembly import open_mission
from auvsampler.mission.config import ConfigError
from auvsampler.mission.mission_fields import read_mission
from auvsampler.mission.scenarios import load_scenario


def _fields(interpolation: str | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m = load_scenario("default").with_setting("truth.displace_m", [300.0, -250.0])
    if interpolation is not None:
        m = m.with_setting("data.interpolation", interpolation)
    setup = open_mission(m)
    try:
        f = setup.fields
        return f.prior_c, f.truth_c, f.grid.land
    finally:
        setup.field.close()


def test_default_is_bilinear_and_cubic_changes_prior_and_truth_between_nodes() -> None:
    prior, truth, land = _fields(None)
    same_prior, same_truth, _ = _fields("linear")
    np.testing.assert_array_equal(prior, same_prior)
    np.testing.assert_array_equal(truth, same_truth)
    cubic_prior, cubic_truth, cubic_land = _fields("cubic")
    np.testing.assert_array_equal(cubic_land, land)
    sea = ~land
    # the embedded field's nodes are about 160 m apart: most 200 m cells fall between them
    assert (np.abs(cubic_truth - truth)[sea] > 1e-6).mean() > 0.5
    assert (np.abs(cubic_prior - prior)[sea] > 1e-6).mean() > 0.5
    # two interpolants of one smooth field: close, not equal
    assert np.abs(cubic_truth - truth)[sea].mean() < 0.01


def test_a_bad_name_is_refused_naming_the_choices() -> None:
    with pytest.raises(ConfigError, match=r"data\.interpolation must be one of linear, cubic"):
        load_scenario("default").with_setting("data.interpolation", "spline")


def test_a_cubic_mission_runs_and_its_config_says_so(tmp_path) -> None:
    """The key is written when it is not the default (a default run's config.toml is as
    before) and the written config runs again."""
    for kind in ("linear", "cubic"):
        m = (load_scenario("default").with_setting("duration_h", 0.25)
             .with_setting("data.interpolation", kind))
        result = run_mission(m, tmp_path / kind)
        assert np.isfinite(result.summary["mae_final"])
        assert result.summary["truth"]["interpolation"] == kind  # the report shows it
    cubic = tomllib.loads((tmp_path / "cubic" / "config.toml").read_text())
    linear = tomllib.loads((tmp_path / "linear" / "config.toml").read_text())
    assert cubic["data"]["interpolation"] == "cubic"
    assert "interpolation" not in linear["data"]


def test_premission_reads_the_file_as_asked(tmp_path, capsys) -> None:
    """``auvsampler premission --interpolation cubic`` writes the prior and truth a cubic
    mission lays, the land the same as bilinear's."""
    maps = {}
    for kind in ("linear", "cubic"):
        out = tmp_path / kind
        assert cli_main(["premission", "--out", str(out), "--nx", "20", "--ny", "20",
                         "--interpolation", kind]) == 0
        maps[kind], _ = read_mission(out)
    lin, cub = maps["linear"], maps["cubic"]
    np.testing.assert_array_equal(lin.grid.land, cub.grid.land)
    sea = ~lin.grid.land
    assert (np.abs(cub.truth_c - lin.truth_c)[sea] > 1e-6).mean() > 0.5
    assert np.abs(cub.prior_c - lin.prior_c)[sea].mean() < 0.01
    capsys.readouterr()


def test_fit_reads_the_file_as_asked(tmp_path, capsys) -> None:
    """``auvsampler fit --interpolation cubic`` fits the time steps as a cubic mission lays
    them (the same grid options as premission)."""
    fitted = {}
    for kind in ("linear", "cubic"):
        out = tmp_path / f"{kind}.json"
        assert cli_main(["fit", "--interpolation", kind, "--nx", "20", "--ny", "20",
                         "--method", "anomalies", "--kernel", "matern32", "--json",
                         str(out)]) == 0
        fitted[kind] = json.loads(out.read_text())["results"][0]
    capsys.readouterr()
    assert fitted["linear"]["variance_c2"] != fitted["cubic"]["variance_c2"]
