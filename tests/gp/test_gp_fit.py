"""Hyperparameter fitting: recovery on synthetic GP draws, likelihood checks, the command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from auvsampler.cli import main
from auvsampler.gp import ExponentialKernel, GridGP
from auvsampler.gp.cells import OceanCells
from auvsampler.gp.config import THESIS_NOISE_VAR_C2
from auvsampler.gp.fit import (
    fit_for_prior,
    fit_from_observations,
    fit_from_time_steps,
    fit_hyperparameters,
    helmert_contrasts,
)
from auvsampler.gp.kernels import make_kernel
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation
from auvsampler.runs.writer import RunWriter

GRID = MissionGrid(63.45, 7.5, 24, 24, 200.0)
TRUE_VAR, TRUE_RANGE, TRUE_NOISE = 0.02, 2_000.0, 4e-3


def draws(kernel: str, n: int, seed: int) -> np.ndarray:
    """``n`` independent draws of GP + noise on GRID's cells, shape (cells, n)."""
    cells = OceanCells(GRID)
    k = cells.kernel_matrix(make_kernel(kernel, TRUE_VAR, TRUE_RANGE))
    chol = np.linalg.cholesky(k + TRUE_NOISE * np.eye(cells.n))
    return chol @ np.random.default_rng(seed).normal(size=(cells.n, n))


@pytest.mark.parametrize("kernel", ["exponential", "matern32"])
def test_recovers_synthetic_parameters(kernel):
    res = fit_hyperparameters(GRID.cell_coords_m(), draws(kernel, 6, seed=1), kernel,
                              max_points=200)
    assert res.kernel == kernel and res.n_points == 200 and res.n_replicates == 6
    assert res.variance_c2 == pytest.approx(TRUE_VAR, rel=0.3)
    assert res.range_m == pytest.approx(TRUE_RANGE, rel=0.35)
    assert TRUE_NOISE / 2 < res.noise_var_c2 < 2 * TRUE_NOISE
    assert res.log_likelihood > res.default_log_likelihood
    assert res.at_bound == ()


def test_time_step_anomalies_and_trend():
    field = draws("matern32", 5, seed=2).T.reshape(5, *GRID.shape)
    ix, iy = np.indices(GRID.shape)
    steps = 7.0 + 0.002 * ix**2 - 0.01 * iy + field  # a smooth trend plus replicate GP fields
    steps[:, 0, 0] = np.nan  # a cell without data is left out
    res = fit_from_time_steps(GRID, steps, "matern32", "anomalies", max_points=200)
    assert res.method == "anomalies" and res.n_replicates == 4  # 5 steps -> 4 contrasts
    assert res.variance_c2 == pytest.approx(TRUE_VAR, rel=0.35)
    assert res.range_m == pytest.approx(TRUE_RANGE, rel=0.35)
    trend = fit_from_time_steps(GRID, steps, "matern32", "trend", max_points=200)
    assert trend.method == "trend" and trend.n_replicates == 1
    with pytest.raises(ValueError, match="method"):
        fit_from_time_steps(GRID, steps, "matern32", "median")
    with pytest.raises(ValueError, match="shape"):
        fit_from_time_steps(GRID, steps[:, :5], "matern32")


def test_fit_for_prior_picks_the_matching_data():
    steps = 7.0 + draws("matern32", 3, seed=4).T.reshape(3, *GRID.shape)
    anomalies = fit_for_prior(GRID, steps, "model-mean", "matern32", max_points=200)
    assert anomalies.method == "anomalies" and anomalies.n_replicates == 2
    flat = fit_for_prior(GRID, steps, "flat", "exponential", max_points=200)
    assert flat.method == "trend" and "constant" in flat.description
    with pytest.raises(ValueError, match="prior"):
        fit_for_prior(GRID, steps, "climatology")


def test_reml_ignores_the_trend():
    y = draws("exponential", 1, seed=3)[:, 0]
    coords = GRID.cell_coords_m()
    east, north = coords.T / 1000.0
    a = fit_hyperparameters(coords, y, trend_degree=2, max_points=200)
    b = fit_hyperparameters(coords, y + 3.0 + 0.5 * east - 0.2 * east * north + 0.1 * north**2,
                            trend_degree=2, max_points=200)
    assert b.log_likelihood == pytest.approx(a.log_likelihood, abs=1e-6)
    assert b.range_m == pytest.approx(a.range_m, rel=1e-4)


def test_helmert_contrasts():
    steps = np.random.default_rng(0).normal(size=(4, 6, 5))
    c = helmert_contrasts(steps)
    assert c.shape == (3, 6, 5)
    dev = steps - steps.mean(axis=0)
    np.testing.assert_allclose((c**2).sum(axis=0), (dev**2).sum(axis=0), rtol=1e-12)
    np.testing.assert_allclose(helmert_contrasts(steps + 5.0), c, atol=1e-12)
    with pytest.raises(ValueError, match="two time steps"):
        helmert_contrasts(steps[:1])


def test_fit_from_observations_and_its_default_likelihood():
    rng = np.random.default_rng(5)
    y = draws("exponential", 1, seed=6)[:, 0]
    picks = rng.choice(GRID.n_cells, 250, replace=False)
    prior = np.full(GRID.shape, 7.5)
    obs = [
        Observation(GRID.cell_of_flat(int(f)), 7.5 + y[f], THESIS_NOISE_VAR_C2, f"o{i}", float(i))
        for i, f in enumerate(picks)
    ]
    res = fit_from_observations(GRID, obs, prior, "exponential", max_points=400)
    assert res.method == "observations" and res.n_points == 250
    assert 0.5 * TRUE_VAR < res.variance_c2 < 2 * TRUE_VAR
    assert 0.5 * TRUE_RANGE < res.range_m < 2 * TRUE_RANGE
    # the thesis's log-likelihood is the GP's own marginal likelihood of the same data
    gp = GridGP(GRID, prior, ExponentialKernel())
    gp.assimilate(obs)
    assert res.default_log_likelihood == pytest.approx(gp.log_marginal_likelihood(), abs=1e-6)
    with pytest.raises(ValueError, match="at least 3"):
        fit_from_observations(GRID, obs[:2], prior)


def test_bad_input():
    coords = GRID.cell_coords_m()
    with pytest.raises(ValueError, match="unknown kernel"):
        fit_hyperparameters(coords, np.zeros(len(coords)), "gaussian")
    with pytest.raises(ValueError, match="finite"):
        fit_hyperparameters(coords, np.full(len(coords), np.nan))
    with pytest.raises(ValueError, match="coords"):
        fit_hyperparameters(coords, np.zeros(5))


def test_fit_command_on_the_embedded_field(tmp_path, capsys):
    out = tmp_path / "fit.json"
    rc = main(["fit", "--nx", "14", "--ny", "12", "--cell-size-m", "600", "--kernel",
               "matern32", "--max-points", "120", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "anomalies" in text and "trend" in text and "seed loglik" in text
    data = json.loads(out.read_text())
    assert [r["method"] for r in data["results"]] == ["anomalies", "trend"]
    for r in data["results"]:
        assert r["kernel"] == "matern32" and r["variance_c2"] > 0 and r["range_m"] > 0
        assert r["log_likelihood"] > r["default_log_likelihood"]


def test_fit_command_on_a_run_folder(tmp_path, capsys):
    grid = MissionGrid(63.45, 7.5, 16, 16, 200.0)
    rng = np.random.default_rng(0)
    with RunWriter(tmp_path / "run") as run:
        run.write_fields(grid, np.full(grid.shape, 7.5), np.full(grid.shape, 7.5))
        for i in range(60):
            ix, iy = (int(v) for v in rng.integers(0, 16, 2))
            run.add_cell(10.0 * i, "auv1", f"auv1/{i}", ix, iy, 7.5 + 0.1 * np.sin(ix / 3.0),
                         2.5e-5, 4)
            if i % 3 == 0:  # shared with a peer: the same sample id again
                run.add_cell(10.0 * i, "auv2", f"auv1/{i}", ix, iy,
                             7.5 + 0.1 * np.sin(ix / 3.0), 2.5e-5, 4)
    rc = main(["fit", "--run", str(tmp_path / "run"), "--kernel", "exponential"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "60 observations" in text and "observations" in text.splitlines()[4]


def test_fit_command_errors(tmp_path, capsys):
    rc = main(["fit", "--data", str(tmp_path / "missing.nc")])
    assert rc == 2
    assert "error:" in capsys.readouterr().err
    assert main(["fit", "--run", str(tmp_path)]) == 2
