"""The [gp] table: defaults, validation messages, building a model."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from auvsampler.gp import ExponentialKernel, GPConfig, GridGP, Matern32Kernel
from auvsampler.gp.fit import FitResult
from auvsampler.gp.model_factory import build_gp, with_fit
from auvsampler.grid import MissionGrid


def test_defaults_are_the_seeds():
    cfg = GPConfig()
    assert (cfg.kernel, cfg.variance_c2, cfg.range_m) == ("exponential", 0.04, 14_000.0)
    assert cfg.noise_var_c2 == pytest.approx(0.005**2)  # tau = 0.005 C is a standard deviation
    assert cfg.backend == "auto" and cfg.ageing_rate_c2_per_s is None and cfg.fit is False


def test_from_toml_table_and_build():
    table = tomllib.loads(
        """
        [gp]
        kernel = "matern32"
        variance_c2 = 0.01
        range_m = 3000
        noise_var_c2 = 1e-4
        backend = "factor"
        ageing_rate_c2_per_s = 1e-9
        fit = true
        """
    )["gp"]
    cfg = GPConfig.from_dict(table)
    assert cfg.range_m == 3000.0 and isinstance(cfg.range_m, float)
    grid = MissionGrid(63.4, 7.5, 8, 6, 200.0)
    gp = build_gp(cfg, grid, np.full(grid.shape, 7.0))
    assert isinstance(gp, GridGP) and gp.backend == "factor"
    assert isinstance(gp.kernel, Matern32Kernel) and gp.kernel.range_m == 3000.0
    assert gp.ageing_rate_c2_per_s == 1e-9
    assert GPConfig.from_dict(cfg.to_dict()) == cfg
    assert "ageing_rate_c2_per_s" not in GPConfig().to_dict()
    assert isinstance(build_gp(GPConfig(), grid, 7.0).kernel, ExponentialKernel)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"range_m": -3}, "gp.range_m must be > 0, got -3"),
        ({"range_m": 0}, "gp.range_m must be > 0, got 0"),
        ({"variance_c2": "big"}, "gp.variance_c2 must be a number, got 'big'"),
        ({"noise_var_c2": float("nan")}, "gp.noise_var_c2 must be a finite number"),
        ({"noise_var_c2": True}, "gp.noise_var_c2 must be a number"),
        ({"kernel": "gaussian"},
         "gp.kernel must be one of exponential, matern32, matern52, got 'gaussian'"),
        ({"backend": "gpu"}, "gp.backend must be one of auto, dense, factor, got 'gpu'"),
        ({"ageing_rate_c2_per_s": -1e-9}, "gp.ageing_rate_c2_per_s must be >= 0"),
        ({"fit": "yes"}, "gp.fit must be true or false, got 'yes'"),
        ({"range": 14000}, "unknown key gp.range (known keys: ageing_rate_c2_per_s"),
    ],
)
def test_validation_messages(table, message):
    with pytest.raises(ValueError) as info:
        GPConfig.from_dict(table)
    assert message in str(info.value)


def test_with_fit_takes_the_fitted_values():
    result = FitResult("matern32", 0.001, 2_500.0, 1e-6, 10.0, -5.0, 100, 2)
    cfg = with_fit(GPConfig(backend="dense"), result)
    assert (cfg.kernel, cfg.variance_c2, cfg.range_m, cfg.noise_var_c2) == (
        "matern32", 0.001, 2_500.0, 1e-6,
    )
    assert cfg.backend == "dense"
