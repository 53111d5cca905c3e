"""The maps a mission's ``[gp]`` settings describe: a fixed :class:`GridGP`, a learning GP, and
the pre-mission fit that resolves ``fit = true`` into fixed hyperparameters.

:class:`~auvsampler.gp.config.GPConfig` holds and validates the settings only; this module is the
one place that turns them into models, so the settings never import the models they describe.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from auvsampler.gp.amplitude import amplitude_from_covariate, spread_covariate
from auvsampler.gp.config import GPConfig
from auvsampler.gp.fit import FitResult, fit_for_prior
from auvsampler.gp.gridgp import AUTO_DENSE_MAX_CELLS, INVERSE_BACKEND, GridGP
from auvsampler.gp.online import LearningGP, premission_hyperparameters
from auvsampler.grid import MissionGrid
from auvsampler.model import MapModel

#: Smallest noise variance a pre-mission fit may set (the model output is smooth on the grid).
MIN_FITTED_NOISE_VAR_C2 = 1e-8


class ModelBuilder(Protocol):
    """Makes a fresh map of the mission (a fixed or a learning GP). ``map_only``: a map no
    planner reads, only its mean and sd (the simulator's combined map when the vehicles do
    not share one): where the factor rows of one large layer would be held, ``8 m n`` bytes,
    it holds ``L^-1`` instead (``4 m^2``; the same posterior to round-off)."""

    def __call__(self, *, map_only: bool = False) -> MapModel: ...


def map_only_backend(config: GPConfig, grid: MissionGrid) -> str:
    """The backend of a map no planner reads (see :class:`ModelBuilder`): ``"inverse"`` where
    ``config.backend`` is ``"auto"`` or ``"factor"`` and the map is one layer of more sea cells
    than the dense limit; otherwise ``config.backend``."""
    one_layer = grid.n_layers == 1
    large = int(grid.ocean.sum()) > AUTO_DENSE_MAX_CELLS
    factor = config.backend in ("auto", "factor")
    return INVERSE_BACKEND if factor and one_layer and large else config.backend


def build_gp(config: GPConfig, grid: MissionGrid, prior_mean_c: np.ndarray | float,
             amplitude: np.ndarray | None = None, backend: str | None = None) -> GridGP:
    """A fresh :class:`GridGP` on ``grid`` with the (fixed) settings of ``config`` (its backend
    ``backend`` when given)."""
    config.check_grid(grid, learning=False)
    return GridGP(
        grid,
        prior_mean_c,
        config.make_kernel(),
        backend=config.backend if backend is None else backend,
        ageing_rate_c2_per_s=config.ageing_rate_c2_per_s,
        amplitude=amplitude,
        vertical_range_m=config.vertical_range_m if grid.n_layers > 1 else None,
        bound_mean=config.bound_to_measured,
        departure_exponent=config.departure_exponent,
    )


def model_builder(config: GPConfig, grid: MissionGrid, prior_mean_c: np.ndarray,
                  steps_c: np.ndarray | None) -> ModelBuilder:
    """A function making fresh, identical models for a mission (one per vehicle, one for the
    combined map). The pre-mission estimate of a learning model is computed once."""
    covariate = None
    if config.amplitude == "model-spread" and steps_c is not None:
        covariate = spread_covariate(steps_c, grid.land)
    if config.learning == "off":
        amplitude = (None if covariate is None
                     else amplitude_from_covariate(covariate, 1.0, grid.ocean))

        def fixed(*, map_only: bool = False) -> MapModel:
            return build_gp(config, grid, prior_mean_c, amplitude,
                            backend=map_only_backend(config, grid) if map_only else None)
        return fixed
    if steps_c is None:
        raise ValueError("gp.learning = 'online' needs the ocean model's time steps")
    start = premission_hyperparameters(grid, steps_c, config.kernel, covariate,
                                       noise_floor_var_c2=MIN_FITTED_NOISE_VAR_C2)

    def learning(*, map_only: bool = False) -> MapModel:
        return LearningGP(grid, prior_mean_c, config.kernel, start, covariate,
                          backend=map_only_backend(config, grid) if map_only else config.backend,
                          noise_floor_var_c2=MIN_FITTED_NOISE_VAR_C2,
                          ageing_rate_c2_per_s=config.ageing_rate_c2_per_s,
                          bound_to_measured=config.bound_to_measured,
                          departure_exponent=config.departure_exponent,
                          sample_noise_var_c2=config.sample_noise_var_c2)
    return learning


def with_fit(config: GPConfig, result: FitResult) -> GPConfig:
    """A copy of ``config`` with the hyperparameters of ``result`` (its vertical range too,
    when fitted on a volume)."""
    vertical = result.vertical_range_m
    return dataclasses.replace(
        config,
        kernel=result.kernel,
        variance_c2=result.variance_c2,
        range_m=result.range_m,
        noise_var_c2=result.noise_var_c2,
        vertical_range_m=config.vertical_range_m if vertical is None else vertical,
    )


def resolve_fit(config: GPConfig, grid: MissionGrid, steps_c: np.ndarray, prior: str
                ) -> tuple[GPConfig, FitResult | None]:
    """With ``fit = true``: a copy with the pre-mission maximum-likelihood fit applied (and
    the fit result); otherwise ``config`` and None. Every transport calls this, so a mission is
    fitted the same way in the simulator and beside a real vehicle."""
    if not config.fit:
        return config, None
    result = fit_for_prior(grid, steps_c, prior, config.kernel)
    fitted = with_fit(config, result)
    fitted.noise_var_c2 = max(fitted.noise_var_c2, MIN_FITTED_NOISE_VAR_C2)
    fitted.fit = False
    return fitted, result
