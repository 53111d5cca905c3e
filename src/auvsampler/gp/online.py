"""A grid GP that learns its hyperparameters from the cells the fleet measures.

:class:`LearningGP` holds a :class:`~auvsampler.gp.gridgp.GridGP` and the observations it was
given (own and peers' alike, since both arrive through :meth:`LearningGP.assimilate`). When the
number held reaches the next step of a doubling schedule (24, 48, 96, ... cells) it refits the
variance, range, noise and the amplitude exponent by the penalised likelihood of
:mod:`auvsampler.gp.online_fit`, warm-started from the current values, and rebuilds the GP with
them: the covariance ``a_i a_j k(d_ij)`` with the amplitude of :mod:`auvsampler.gp.amplitude`,
about the ocean model's prior. The likelihood also estimates the field's mean offset from the
prior (reported with each refit as ``offset_c``), but the map does not add it: an offset moves
every cell of the area, and the first refits' cells all lie near the launch points, whose
water need not be the area's (on the forecast-error suite, adding it made the map worse than
the forecast after 14 of 30 runs' first refit, by up to 21 %). The GP carries a measured
offset as far as its range reaches. Every planner call
therefore sees the current model. Refits are bounded (at most ``max_fit_points`` observations,
``max_iterations`` optimiser steps) and happen ``log2(cells / 24)`` times in a mission (on a
volume, from 768 cells on, each time the count quadruples). The range
is also capped at the extent of the data (or the pre-mission estimate, if longer): a line of
cells, however smooth along it, says nothing about correlations beyond its length.

The first hyperparameters come from the ocean model's time steps before the mission
(:func:`premission_hyperparameters`), so no area needs hand-tuning; they are also the centre
of the weak prior every refit is penalised towards. Refits are deterministic: the same
observations in the same order give the same model.

On a grid of several depth layers the model maps the volume (see :class:`GridGP`) and the
vertical range is a fifth hyperparameter: estimated before the mission from the steps of every
layer and learned by each refit within half the smallest layer spacing to ten times the depth
span (:func:`~auvsampler.gp.vertical.vertical_range_bounds_m`). The amplitude covariate stays
horizontal, one value per ``(ix, iy)`` for every layer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from auvsampler.blas_threads import one_blas_thread
from auvsampler.gp.amplitude import amplitude_from_covariate
from auvsampler.gp.fit import fit_hyperparameters, helmert_contrasts
from auvsampler.gp.gridgp import GridGP
from auvsampler.gp.kernels import make_kernel
from auvsampler.gp.online_fit import (
    FitBounds,
    Hyperparameters,
    PenalisedLikelihood,
    fit_penalised,
)
from auvsampler.gp.vertical import time_step_points, vertical_range_bounds_m
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation, observation_noise_var_c2

#: The first refit happens at this many observations; later ones each time it doubles.
FIRST_REFIT_CELLS = 24

#: On a volume, refits from this many observations on happen each time it quadruples: a
#: volume's rebuild costs ``O(m^2 n)`` with six times the cells of a layer (a refit at 1 536
#: observations of a 6 x 50 x 50 volume cost ~2.5 s of CPU, more than all earlier ones), and by
#: then the estimate has settled (on the embedded field's 6-layer mission the refit at 1 536
#: moved no parameter more than 10 % and left the final MAE 4.1e-3 C against 4.0e-3 without).
VOLUME_SLOW_REFIT_CELLS = 768

#: Largest range the search may reach, as a multiple of the grid's diagonal.
MAX_RANGE_DIAGONALS = 2.0


@dataclass(frozen=True)
class Refit:
    """One refit: when (observations held), the result and its cost (fit and rebuild)."""

    n_observations: int
    parameters: Hyperparameters
    seconds: float = 0.0


def learned_summary(model: object) -> dict[str, Any]:
    """For a run's summary: the learning model's start, final values and refits (or {})."""
    if not isinstance(model, LearningGP):
        return {}
    return {
        "learning": "online",
        "premission": model.start_parameters.as_dict(),
        "learned": model.parameters.as_dict(),
        "refits": [{"observations": r.n_observations, "seconds": round(r.seconds, 4),
                    **r.parameters.as_dict()} for r in model.refits],
    }


def premission_hyperparameters(grid: MissionGrid, steps_c: np.ndarray, kernel: str,
                               covariate: np.ndarray | None, noise_floor_var_c2: float,
                               max_points: int = 400) -> Hyperparameters:
    """The starting hyperparameters, fitted to the ocean model's time steps on the grid.

    The steps' deviations from their mean (the time-mean prior's error, as far as the model
    itself can tell) are fitted by maximum likelihood; with a covariate they are first divided
    by the amplitude with exponent 1, the value the steps' own spread implies. A volume's
    steps are ``(n_steps, n_layers, nx, ny)``; their fit gives the vertical range too.
    """
    beta = 1.0 if covariate is not None else 0.0
    amp = (np.ones(grid.shape) if covariate is None
           else amplitude_from_covariate(covariate, beta, grid.ocean))
    plane, depths, series = time_step_points(grid, steps_c)
    coords = grid.cell_coords_m()[plane]
    data = helmert_contrasts(series).T
    data = data / amp.ravel()[plane][:, None]
    vertical_bounds_m = None if depths is None else vertical_range_bounds_m(grid.depths_m)
    # One BLAS thread: the fit's Cholesky factors (max_points^2) are small, so threads only
    # contend (a hundred times slower on a busy machine), and one thread gives the same bits
    # on every machine, whatever its number of cores.
    with one_blas_thread():
        fit = fit_hyperparameters(coords, data, kernel, max_points=max_points,
                                  description="pre-mission anomalies", method="anomalies",
                                  depths_m=depths, vertical_bounds_m=vertical_bounds_m)
    return Hyperparameters(
        variance_c2=max(fit.variance_c2, 1e-9),
        range_m=fit.range_m,
        noise_var_c2=max(fit.noise_var_c2, noise_floor_var_c2),
        beta=beta,
        vertical_range_m=fit.vertical_range_m,
    )


class LearningGP:
    """Grid GP whose hyperparameters are re-estimated online (see the module docstring).

    It implements :class:`~auvsampler.model.MapModel` (and ``copy``), delegating the map's
    queries to the current :class:`GridGP`.
    """

    def __init__(self, grid: MissionGrid, prior_mean_c: np.ndarray, kernel: str,
                 start: Hyperparameters, covariate: np.ndarray | None = None, *,
                 backend: str = "auto", max_fit_points: int = 300,
                 max_iterations: int = 25, noise_floor_var_c2: float = 1e-8,
                 ageing_rate_c2_per_s: float | None = None,
                 bound_to_measured: bool = False, departure_exponent: float = 0.0,
                 sample_noise_var_c2: float = 0.0) -> None:
        self.grid = grid
        self.sample_noise_var_c2 = float(sample_noise_var_c2)
        """Each sample's noise variance: an observation of n samples adds this over n to the
        learned noise (0: none)."""
        self.ageing_rate_c2_per_s = ageing_rate_c2_per_s
        self.bound_to_measured = bool(bound_to_measured)
        self.departure_exponent = float(departure_exponent)
        self.kernel_name = kernel
        self.backend_requested = backend
        self.covariate = covariate
        self.max_fit_points = int(max_fit_points)
        self.max_iterations = int(max_iterations)
        self.noise_floor_var_c2 = float(noise_floor_var_c2)
        self._base_prior = np.asarray(prior_mean_c, float)
        self._start = start
        self.parameters = start
        self.refits: list[Refit] = []
        self._next_refit = FIRST_REFIT_CELLS
        self._obs: list[Observation] = []
        diag_m = math.hypot(grid.nx, grid.ny) * grid.cell_size_m
        vertical = None
        if grid.n_layers > 1:
            if start.vertical_range_m is None:
                raise ValueError(f"a grid of {grid.n_layers} depth layers needs a starting "
                                 "vertical_range_m")
            vertical = vertical_range_bounds_m(grid.depths_m)
        self._bounds = FitBounds(range_m=(2.0 * grid.cell_size_m, MAX_RANGE_DIAGONALS * diag_m),
                                 vertical_range_m=vertical)
        self._gp = self._build(start)

    # -- the current model ------------------------------------------------------------------
    def _build(self, p: Hyperparameters) -> GridGP:
        amplitude = None
        if self.covariate is not None and p.beta != 0.0:
            amplitude = amplitude_from_covariate(self.covariate, p.beta, self.grid.ocean)
        prior = self._base_prior
        volume = self.grid.n_layers > 1
        land = self.grid.layer_land if volume else self.grid.land
        return GridGP(self.grid, np.where(land, 0.0, prior),
                      make_kernel(self.kernel_name, p.variance_c2, p.range_m),
                      backend=self.backend_requested, amplitude=amplitude,
                      ageing_rate_c2_per_s=self.ageing_rate_c2_per_s,
                      vertical_range_m=p.vertical_range_m if volume else None,
                      bound_mean=self.bound_to_measured,
                      departure_exponent=self.departure_exponent)

    def _for_model(self, observations: list[Observation],
                   p: Hyperparameters | None = None) -> list[Observation]:
        """The observations with the noise they count with under ``p`` (default: the current
        parameters)."""
        noise = (self.parameters if p is None else p).noise_var_c2
        sample = self.sample_noise_var_c2
        return [replace(o, noise_var_c2=observation_noise_var_c2(noise, sample, o.n_samples))
                for o in observations]

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._gp, name)

    @property
    def kernel(self) -> Any:
        return self._gp.kernel

    @property
    def start_parameters(self) -> Hyperparameters:
        """The pre-mission estimate the model started from (and its prior's centre)."""
        return self._start

    # -- observations ------------------------------------------------------------------------
    @property
    def n_observations(self) -> int:
        return len(self._obs)

    @property
    def observations(self) -> list[Observation]:
        """Observations held, in assimilation order, as they were given (a new list)."""
        return list(self._obs)

    def has(self, sample_id: str) -> bool:
        return self._gp.has(sample_id)

    def assimilate(self, observations: Iterable[Observation]) -> int:
        """Condition on new observations (repeats skipped); refit when the schedule says so.

        Like :meth:`GridGP.assimilate` an observation of a layer the map lacks, or on its
        layer's land, raises ValueError and changes nothing."""
        given: list[Observation] = ([observations] if isinstance(observations, Observation)
                                    else list(observations))
        before = self._gp.n_observations
        n = self._gp.assimilate(self._for_model(given))  # validates; raises leaving all as was
        if not n:
            return 0
        first: dict[str, Observation] = {}
        for o in given:
            first.setdefault(o.sample_id, o)
        fresh = [first[o.sample_id] for o in self._gp.observations[before:]]
        self._obs.extend(fresh)
        if len(self._obs) >= self._next_refit:
            self.refit()
            while self._next_refit <= len(self._obs):
                slow = self.grid.n_layers > 1 and self._next_refit >= VOLUME_SLOW_REFIT_CELLS
                self._next_refit *= 4 if slow else 2
        return n

    def refit(self) -> Hyperparameters:
        """Re-estimate the hyperparameters from the observations held and rebuild the GP."""
        obs = self._obs
        if len(obs) < 5:
            return self.parameters
        t0 = time.perf_counter()
        step = max(1, math.ceil(len(obs) / self.max_fit_points))
        chosen = obs[::step]
        ix = np.array([o.cell[0] for o in chosen])
        iy = np.array([o.cell[1] for o in chosen])
        east, north = self.grid.cell_east_north_m(ix, iy)
        coords = np.column_stack([np.asarray(east, float), np.asarray(north, float)])
        depths = None
        if self.grid.n_layers == 1:
            resid = np.array([o.value_c for o in chosen]) - self._base_prior[ix, iy]
        else:
            layer = np.array([o.layer for o in chosen])
            resid = np.array([o.value_c for o in chosen]) - self._base_prior[layer, ix, iy]
            depths = np.asarray(self.grid.depths_m, float)[layer]
        sea = self.grid.ocean
        z = np.zeros(len(chosen)) if self.covariate is None else self.covariate[ix, iy]
        z_norm = np.zeros(1) if self.covariate is None else self.covariate[sea]
        known = None
        if self.sample_noise_var_c2:
            known = np.array([observation_noise_var_c2(0.0, self.sample_noise_var_c2,
                                                       o.n_samples) for o in chosen])
        lik = PenalisedLikelihood(coords, resid, z, z_norm, self.kernel_name, self._start,
                                  depths, known)
        # data spanning d metres say nothing of correlations beyond d: cap the range there
        # (or at the pre-mission estimate, when that is longer)
        extent_m = float(lik.dist_m.max())
        lo, hi = self._bounds.range_m
        cap = min(hi, max(extent_m, self._start.range_m, lo * 1.01))
        bounds = replace(self._bounds, range_m=(lo, cap))
        new = fit_penalised(lik, self.parameters, bounds,
                            learn_beta=self.covariate is not None,
                            max_iterations=self.max_iterations)
        new = replace(new, noise_var_c2=max(new.noise_var_c2, self.noise_floor_var_c2))
        time_s = self._gp.time_s
        del self._gp  # the old model's arrays are freed before the new model's are made
        try:
            self._gp = self._conditioned(new, time_s)
        except ValueError:
            self._gp = self._conditioned(self.parameters, time_s)  # the model as it was
            raise
        self.parameters = new
        self.refits.append(Refit(len(obs), new, time.perf_counter() - t0))
        return new

    def _conditioned(self, p: Hyperparameters, time_s: float | None) -> GridGP:
        """A GP with ``p`` conditioned on every observation held, its data aged from
        ``time_s`` (the map time of the model it replaces)."""
        gp = self._build(p)
        if time_s is not None:
            gp.set_time(time_s)
        gp.assimilate(self._for_model(self._obs, p))
        return gp

    # -- copies -------------------------------------------------------------------------------
    def copy(self) -> LearningGP:
        """An independent copy (assimilating into one never changes the other)."""
        new = object.__new__(LearningGP)
        new.__dict__.update(self.__dict__)
        new._gp = self._gp.copy()
        new._obs = list(self._obs)
        new.refits = list(self.refits)
        return new

    def __repr__(self) -> str:
        p = self.parameters
        return (f"LearningGP({self.grid.nx}x{self.grid.ny}, {len(self._obs)} observations, "
                f"variance_c2={p.variance_c2:.3g}, range_m={p.range_m:.0f}, "
                f"noise_var_c2={p.noise_var_c2:.3g}, beta={p.beta:.2f}, "
                + ("" if p.vertical_range_m is None
                   else f"vertical_range_m={p.vertical_range_m:.3g}, ")
                + f"{len(self.refits)} refits)")
