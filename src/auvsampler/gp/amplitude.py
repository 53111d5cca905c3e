"""Where the prior is expected to be wrong: a per-cell covariate for a non-stationary GP.

The ocean model's own time steps disagree most where the water moves across gradients (fronts,
filaments, eddies) and least in still, uniform water. The spread of the steps at a cell is
therefore a pre-mission guess of how far the prior (their mean) may be from the truth there.
:func:`spread_covariate` turns it into a standardised covariate ``z`` (mean 0, sd 1 over the
sea cells, on a log scale; see below), and :func:`amplitude_from_covariate` into the GP's
per-cell amplitude ``a = exp(beta z)``, normalised so the mean of ``a^2`` over the sea is 1:
``variance_c2`` keeps its meaning of an average prior variance. ``beta = 0`` is the stationary
model; how much the spread really predicts the error is learned from the measurements
(:mod:`auvsampler.gp.online`).

The log spread is standardised by its sd over the sea, but never by less than
:data:`LOG_SPREAD_SD_FLOOR`. A spread that is nearly the same everywhere (steps that differ by
a constant, or a Kelvin file whose spread differs from the Celsius one by float rounding) has a
log sd of about 1e-14 (the embedded field's first step, later steps 0.03 C warmer each, on the
default grid); divided by that sd, rounding noise became a covariate of sd 1, an amplitude
varying several-fold from cell to cell, and the final maps of that ocean written in C and in K
differed by up to 0.026 C (``benchmarks/odd_files.py``). Against the floor such a covariate is
near 0 everywhere and the amplitude near 1: the stationary model, as the spread has nothing to
say. Spreads that do vary are standardised as before (the embedded field's log sd is 0.70 on
the default grid, 0.48 on the volume's; the development suite's areas 0.33 to 0.88).
"""

from __future__ import annotations

import warnings

import numpy as np

#: The spread's floor, as a fraction of its median over the sea: water where the steps agree
#: exactly is not taken to be known exactly.
SPREAD_FLOOR_FRACTION = 0.1

#: The smallest sd the log spread is standardised by: a spread whose log varies by less over the
#: sea (about +-25 %) gives a covariate of sd below 1, in proportion (see the module docstring).
LOG_SPREAD_SD_FLOOR = 0.25


def spread_covariate(steps_c: np.ndarray, land: np.ndarray) -> np.ndarray | None:
    """Standardised log spread of the time steps per cell ``(nx, ny)``, 0 on land (sd 1 over
    the sea, less where the log spread's own sd is below :data:`LOG_SPREAD_SD_FLOOR`).

    ``steps_c`` is ``(n_steps, nx, ny)``, or ``(n_steps, n_layers, nx, ny)`` for a volume: the
    spread of a column is then the mean of its sea layers' spreads (the covariate, like the
    amplitude, is horizontal). Returns None when there is nothing to learn from (fewer than two
    steps, or steps that agree everywhere).
    """
    steps = np.asarray(steps_c, dtype=float)
    if steps.ndim not in (3, 4) or steps.shape[0] < 2:
        return None
    top = steps if steps.ndim == 3 else steps[:, 0]
    sea = ~np.asarray(land, bool) & np.isfinite(top).all(axis=0)
    if sea.sum() < 2:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        spread = np.nanstd(steps, axis=0)
        if steps.ndim == 4:
            spread = np.nanmean(spread, axis=0)
    floor = SPREAD_FLOOR_FRACTION * float(np.median(spread[sea]))
    if not floor > 0:
        return None
    logs = np.log(spread[sea] + floor)
    sd = float(logs.std())
    if not sd > 0:
        return None
    z = np.zeros(spread.shape)
    z[sea] = (logs - logs.mean()) / max(sd, LOG_SPREAD_SD_FLOOR)
    return z


def amplitude_from_covariate(z: np.ndarray, beta: float, sea: np.ndarray) -> np.ndarray:
    """Per-cell amplitude ``exp(beta z)`` with mean square 1 over ``sea``; 1 on land."""
    a = np.exp(float(beta) * np.asarray(z, float))
    norm = float(np.sqrt(np.mean(a[sea] ** 2)))
    a = a / norm
    a[~sea] = 1.0
    return a
