"""Penalised (restricted) likelihood of the learning GP's hyperparameters.

The model for the residuals ``r = y - prior`` at observed cells is

    r = F b + a_beta(z) * f + e,   f ~ GP(0, variance_c2 * rho_range),   e ~ N(0, noise_var_c2)

with ``a_beta`` the per-cell amplitude of :mod:`auvsampler.gp.amplitude` (``beta = 0``: the
stationary model) and ``F b`` a trend, profiled out by generalised least squares (REML, so the
trend does not shrink the
variance). The four parameters ``x = (log variance, log range, log noise, beta)`` maximise the
restricted log-likelihood plus a Gaussian log-prior centred on the pre-mission estimate. The
prior is weak where data decide (the variance, the noise), firmer on the range, which a few
clustered cells cannot pin down: without it a handful of cells along one line gives a range of
tens of kilometres, which then extrapolates their values over the whole area.

On a grid of several depth layers the field's covariance is separable (horizontal kernel times
the correlation of depth separation, :mod:`auvsampler.gp.vertical`) and a fifth parameter,
``log vertical_range_m``, is learned with its own log-prior around the pre-mission value. The
amplitude stays horizontal: one covariate value per ``(ix, iy)``, the same at every layer.

Cost is bounded: at most ``max_points`` observations (an even subsample in assimilation order)
and at most ``max_iterations`` L-BFGS-B steps, each a few Cholesky factorisations of
``max_points^2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve
from scipy.optimize import minimize
from scipy.spatial.distance import cdist

from auvsampler.gp.kernels import make_kernel

#: Prior sds of (log variance, log range, log noise, beta) around the pre-mission estimate.
PRIOR_SD = (1.0, 0.5, 1.5, 0.5)

#: Prior sd of log vertical range around the pre-mission estimate (a volume's fifth parameter).
VERTICAL_PRIOR_SD = 0.7

#: Bounds of beta, the amplitude exponent.
BETA_BOUNDS = (-1.0, 2.0)


@dataclass(frozen=True)
class Hyperparameters:
    """One state of the learning GP: covariance, noise, amplitude exponent and trend."""

    variance_c2: float
    range_m: float
    noise_var_c2: float
    beta: float = 0.0
    trend_c: float = 0.0  # offset of the field from the ocean model's prior, C (reported only)
    vertical_range_m: float | None = None  # correlation range across depth layers (volumes)

    def as_vector(self) -> np.ndarray:
        """``(log variance, log range, log noise, beta)``, then ``log vertical_range_m`` when
        set (a volume)."""
        x = [math.log(self.variance_c2), math.log(self.range_m),
             math.log(self.noise_var_c2), self.beta]
        if self.vertical_range_m is not None:
            x.append(math.log(self.vertical_range_m))
        return np.array(x)

    def with_vector(self, x: np.ndarray) -> Hyperparameters:
        vertical = self.vertical_range_m if len(x) < 5 else math.exp(x[4])
        return replace(self, variance_c2=math.exp(x[0]), range_m=math.exp(x[1]),
                       noise_var_c2=math.exp(x[2]), beta=float(x[3]), vertical_range_m=vertical)

    def as_dict(self) -> dict[str, float]:
        out = {"variance_c2": self.variance_c2, "range_m": self.range_m,
               "noise_var_c2": self.noise_var_c2, "amplitude_exponent": self.beta,
               "offset_c": self.trend_c}
        if self.vertical_range_m is not None:
            out["vertical_range_m"] = self.vertical_range_m
        return out


@dataclass(frozen=True)
class FitBounds:
    """Hard limits of the search (log-space for the positive parameters)."""

    range_m: tuple[float, float]
    variance_c2: tuple[float, float] = (1e-9, 10.0)
    noise_var_c2: tuple[float, float] = (1e-9, 1.0)
    beta: tuple[float, float] = BETA_BOUNDS
    vertical_range_m: tuple[float, float] | None = None  # a volume's vertical range

    def as_list(self, learn_beta: bool) -> list[tuple[float, float]]:
        beta = self.beta if learn_beta else (0.0, 0.0)
        box = [tuple(math.log(v) for v in self.variance_c2),
               tuple(math.log(v) for v in self.range_m),
               tuple(math.log(v) for v in self.noise_var_c2), beta]
        if self.vertical_range_m is not None:
            box.append(tuple(math.log(v) for v in self.vertical_range_m))
        return box  # type: ignore[return-value]


class PenalisedLikelihood:
    """The criterion for one data set (points, residuals, covariate; with ``depths_m``, the
    points' depths, and a ``centre`` with a vertical range: the volume's five parameters;
    ``known_noise_var_c2``: each point's noise variance besides the learned one, e.g. its
    samples' noise over their count)."""

    def __init__(self, coords_m: np.ndarray, resid_c: np.ndarray, z: np.ndarray,
                 z_norm: np.ndarray, kernel: str, centre: Hyperparameters,
                 depths_m: np.ndarray | None = None,
                 known_noise_var_c2: np.ndarray | None = None) -> None:
        if (depths_m is None) != (centre.vertical_range_m is None):
            raise ValueError("a volume's likelihood needs both the points' depths and a "
                             "vertical range to centre on; a single layer's neither")
        self.dist_m = cdist(coords_m, coords_m)
        self.dz_m = (None if depths_m is None
                     else np.abs(np.subtract.outer(np.asarray(depths_m, float),
                                                   np.asarray(depths_m, float))))
        self.resid = np.asarray(resid_c, float)
        self.z = np.asarray(z, float)
        self.z_norm = np.asarray(z_norm, float)  # covariate over all sea cells, for the norm
        self.kernel = kernel
        self.centre = centre.as_vector()
        self.prior_sd = np.array(PRIOR_SD if depths_m is None else (*PRIOR_SD, VERTICAL_PRIOR_SD))
        self.design = np.ones((len(self.resid), 1))
        self.known_noise_var_c2 = (None if known_noise_var_c2 is None
                                   else np.asarray(known_noise_var_c2, float))
        self._norm_of = (0.0, 1.0)  # (beta, the amplitude's norm at beta)

    def amplitude(self, beta: float) -> np.ndarray:
        if beta == 0.0:
            return np.ones_like(self.z)
        return np.exp(beta * self.z) / self._norm(beta)

    def _norm(self, beta: float) -> float:
        """The amplitude's norm over every sea cell, kept for the last ``beta`` (an optimiser's
        differences in the other parameters keep it)."""
        if self._norm_of[0] != beta:
            self._norm_of = (beta, math.sqrt(float(np.mean(np.exp(2.0 * beta * self.z_norm)))))
        return self._norm_of[1]

    def _solve(self, x: np.ndarray) -> tuple[float, np.ndarray] | None:
        """``(restricted log-likelihood, GLS trend)`` at ``x``; None where singular."""
        variance, range_m, noise, beta = math.exp(x[0]), math.exp(x[1]), math.exp(x[2]), x[3]
        a = self.amplitude(beta)
        c = make_kernel(self.kernel, variance, range_m)(self.dist_m)
        if self.dz_m is not None:
            c *= make_kernel(self.kernel, 1.0, math.exp(x[4]))(self.dz_m)
        c *= a[:, None]
        c *= a[None, :]
        c[np.diag_indices_from(c)] += (noise if self.known_noise_var_c2 is None
                                       else noise + self.known_noise_var_c2)
        try:
            cf = cho_factor(c, lower=True, check_finite=False)
            ci_f = cho_solve(cf, self.design, check_finite=False)
            ci_r = cho_solve(cf, self.resid, check_finite=False)
            g = self.design.T @ ci_f
            gf = cho_factor(g, lower=True, check_finite=False)
        except (LinAlgError, ValueError):
            return None
        b = cho_solve(gf, self.design.T @ ci_r, check_finite=False)
        quad = float(self.resid @ ci_r - (self.design.T @ ci_r) @ b)
        logdet = 2.0 * float(np.log(np.diag(cf[0])).sum())
        logdet_g = 2.0 * float(np.log(np.diag(gf[0])).sum())
        dof = len(self.resid) - self.design.shape[1]
        ll = -0.5 * (quad + logdet + logdet_g + dof * math.log(2.0 * math.pi))
        return ll, b

    def objective(self, x: np.ndarray) -> float:
        """Minus (restricted log-likelihood + log-prior)."""
        solved = self._solve(x)
        if solved is None or not math.isfinite(solved[0]):
            return 1e30
        dev = (x - self.centre) / self.prior_sd
        return -(solved[0] - 0.5 * float(dev @ dev))

    def trend(self, x: np.ndarray) -> float:
        solved = self._solve(x)
        return 0.0 if solved is None else float(solved[1][0])


def fit_penalised(lik: PenalisedLikelihood, start: Hyperparameters, bounds: FitBounds,
                  learn_beta: bool, max_iterations: int = 25) -> Hyperparameters:
    """The hyperparameters maximising ``lik``'s criterion, from ``start`` (a warm start)."""
    box = bounds.as_list(learn_beta)
    x0 = np.clip(start.as_vector(), [b[0] for b in box], [b[1] for b in box])
    if not learn_beta:
        x0[3] = 0.0
    best = minimize(lik.objective, x0, method="L-BFGS-B", bounds=box,
                    options={"maxiter": max_iterations})
    x = best.x if lik.objective(best.x) <= lik.objective(x0) else x0
    return replace(start.with_vector(x), trend_c=lik.trend(x))
