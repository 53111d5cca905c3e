"""Maximum-likelihood hyperparameters (variance, range, noise) of the grid GP.

The model for data ``y`` (``p`` points, ``r`` independent replicates) is
``y ~ N(F beta, sigma2 (R_range + eta I))`` with ``R`` the kernel's correlation and
``tau2 = eta * sigma2`` the noise (nugget) variance. ``sigma2`` is profiled out analytically and
``(log range, log eta)`` are optimised with L-BFGS-B from a few starting ranges. With a trend
design ``F`` (a polynomial in east/north) the criterion is the restricted likelihood (REML),
which does not shrink the variance for the fitted trend; with no trend it is the plain
likelihood. Many cells are handled by a fixed random subsample of ``max_points`` cells (the
same one for every replicate), so one evaluation is one Cholesky of ``max_points^2``.

Two data sources are provided:

* :func:`fit_from_time_steps` - what a user has before a mission, the ocean model's time steps
  on the mission grid. ``method="anomalies"``: the deviations of the steps from their time
  mean, i.e. the error of the time-mean prior (``n_steps - 1`` Helmert contrasts, exactly the
  likelihood with a free mean per cell). ``method="trend"``: the time-mean field around a
  quadratic trend, i.e. the spatial variability of the field itself.
* :func:`fit_from_observations` - data collected so far: residuals of observations from the
  prior mean (no trend).

:func:`fit_for_prior` picks the time-step fit that matches a mission's prior (anomalies for the
time-mean prior, the field around a constant for a flat prior).

Every result carries the log-likelihood of the thesis's defaults on the same data.

With the points' depths (a volume of depth layers) the correlation is separable,
``R = rho(d / range) * rho(dz / vertical_range)`` (:mod:`auvsampler.gp.vertical`), and
``log vertical_range`` is optimised too; time steps of a volume, ``(n_steps, n_layers, nx, ny)``,
give such a fit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve
from scipy.optimize import minimize
from scipy.spatial.distance import cdist

from auvsampler.gp.config import THESIS_NOISE_VAR_C2, THESIS_RANGE_M, THESIS_VARIANCE_C2
from auvsampler.gp.kernels import KERNELS, make_kernel
from auvsampler.gp.vertical import time_step_points, vertical_range_bounds_m
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation

#: Bounds of the noise-to-signal variance ratio eta.
ETA_BOUNDS = (1e-9, 10.0)


@dataclass(frozen=True)
class FitResult:
    """Fitted hyperparameters and how well they (and the thesis's defaults) explain the data."""

    kernel: str
    variance_c2: float
    range_m: float
    noise_var_c2: float
    log_likelihood: float
    default_log_likelihood: float
    n_points: int
    n_replicates: int
    description: str = ""
    method: str = ""
    converged: bool = True
    at_bound: tuple[str, ...] = ()
    vertical_range_m: float | None = None  # fitted on a volume only

    def as_dict(self) -> dict[str, object]:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        if self.vertical_range_m is None:
            del out["vertical_range_m"]
        return out


def _trend_design(coords_m: np.ndarray, degree: int | None) -> np.ndarray | None:
    if degree is None:
        return None
    if degree not in (0, 1, 2):
        raise ValueError(f"trend_degree must be None, 0, 1 or 2, got {degree!r}")
    scale = max(float(np.ptp(coords_m, axis=0).max()), 1.0)
    e, n = ((coords_m - coords_m.mean(axis=0)) / scale).T
    cols = [np.ones_like(e)]
    if degree >= 1:
        cols += [e, n]
    if degree >= 2:
        cols += [e * e, e * n, n * n]
    return np.column_stack(cols)


class _Likelihood:
    """Gaussian (restricted) log-likelihood of replicate data on fixed points."""

    def __init__(
        self, dist_m: np.ndarray, data: np.ndarray, kernel: str, design: np.ndarray | None,
        dz_m: np.ndarray | None = None,
    ) -> None:
        self.dist_m = dist_m
        self.dz_m = dz_m  # depth separations of a volume's points (None: one layer)
        self.vertical_range_m = 1.0
        self.data = data  # (p, r)
        self.kernel = kernel
        self.design = design
        self.p, self.r = data.shape
        self.t = 0 if design is None else design.shape[1]
        self.dof = self.r * (self.p - self.t)
        self._ftf_logdet = 0.0
        if design is not None:
            self._ftf_logdet = float(np.linalg.slogdet(design.T @ design)[1])

    def _parts(self, range_m: float, eta: float) -> tuple[float, float] | None:
        """``(Phi, log|Q| + log|F^T Q^-1 F|)`` for ``Q = R_range + eta I``, or None if singular."""
        q = make_kernel(self.kernel, 1.0, range_m)(self.dist_m)
        if self.dz_m is not None:
            q *= make_kernel(self.kernel, 1.0, self.vertical_range_m)(self.dz_m)
        q[np.diag_indices_from(q)] += eta
        try:
            cf = cho_factor(q, lower=True, check_finite=False)
        except LinAlgError:
            return None
        logdet = 2.0 * float(np.log(np.diag(cf[0])).sum())
        qi_y = cho_solve(cf, self.data, check_finite=False)
        if self.design is None:
            phi = float(np.einsum("ij,ij->", self.data, qi_y))
            return phi, logdet
        qi_f = cho_solve(cf, self.design, check_finite=False)
        ftqf = self.design.T @ qi_f
        try:
            cf2 = cho_factor(ftqf, lower=True, check_finite=False)
        except LinAlgError:
            return None
        beta = cho_solve(cf2, self.design.T @ qi_y, check_finite=False)
        resid = self.data - self.design @ beta
        phi = float(np.einsum("ij,ij->", resid, qi_y - qi_f @ beta))
        return phi, logdet + 2.0 * float(np.log(np.diag(cf2[0])).sum())

    def profiled(self, log_range: float, log_eta: float) -> float:
        """Log-likelihood maximised over sigma2, as a function of range and eta."""
        parts = self._parts(math.exp(log_range), math.exp(log_eta))
        if parts is None or parts[0] <= 0:
            return -1e300
        phi, logdets = parts
        s2 = phi / self.dof
        return -0.5 * (
            self.dof * math.log(s2) + self.r * logdets + self.dof * (1.0 + math.log(2 * math.pi))
        ) + 0.5 * self.r * self._ftf_logdet

    def sigma2_hat(self, range_m: float, eta: float) -> float:
        parts = self._parts(range_m, eta)
        if parts is None:
            raise ValueError("the covariance is singular at the fitted parameters")
        return parts[0] / self.dof

    def at(self, kernel: str, variance_c2: float, range_m: float, noise_var_c2: float) -> float:
        """Log-likelihood at given hyperparameters (not profiled)."""
        saved = self.kernel
        self.kernel = kernel
        try:
            parts = self._parts(range_m, noise_var_c2 / variance_c2)
        finally:
            self.kernel = saved
        if parts is None:
            return -math.inf
        phi, logdets = parts
        return -0.5 * (
            self.dof * math.log(variance_c2)
            + self.r * logdets
            + phi / variance_c2
            + self.dof * math.log(2 * math.pi)
        ) + 0.5 * self.r * self._ftf_logdet


def fit_hyperparameters(
    coords_m: np.ndarray,
    data_c: np.ndarray,
    kernel: str = "exponential",
    *,
    trend_degree: int | None = None,
    max_points: int = 500,
    range_bounds_m: tuple[float, float] | None = None,
    seed: int = 0,
    description: str = "",
    method: str = "",
    depths_m: np.ndarray | None = None,
    vertical_bounds_m: tuple[float, float] | None = None,
) -> FitResult:
    """Fit variance, range and noise of ``kernel`` to data at points (east, north in metres).

    ``data_c`` has shape ``(p,)`` or ``(p, r)`` for ``r`` independent zero-mean replicates
    (or replicates around a polynomial trend of degree ``trend_degree``, fitted by REML).
    With ``depths_m`` (``(p,)``, the points' depths) the vertical range is fitted too, within
    ``vertical_bounds_m``.
    """
    if kernel not in KERNELS:
        raise ValueError(f"unknown kernel {kernel!r}; choose one of {', '.join(sorted(KERNELS))}")
    coords = np.asarray(coords_m, dtype=float)
    data = np.asarray(data_c, dtype=float)
    if data.ndim == 1:
        data = data[:, None]
    if coords.ndim != 2 or coords.shape[1] != 2 or data.ndim != 2 or data.shape[0] != len(coords):
        raise ValueError(
            f"need coords (p, 2) and data (p,) or (p, r); got {coords.shape} and {data.shape}"
        )
    if not np.isfinite(data).all() or not np.isfinite(coords).all():
        raise ValueError("coordinates and data must be finite (drop land / missing cells first)")
    if max_points < 3:
        raise ValueError(f"max_points must be >= 3, got {max_points}")
    depths = None if depths_m is None else np.asarray(depths_m, dtype=float)
    if depths is not None and (depths.shape != (len(coords),) or vertical_bounds_m is None):
        raise ValueError(f"depths_m needs shape ({len(coords)},) and vertical_bounds_m")
    if len(coords) > max_points:
        keep = np.sort(np.random.default_rng(seed).choice(len(coords), max_points, replace=False))
        coords, data = coords[keep], data[keep]
        depths = None if depths is None else depths[keep]
    design = _trend_design(coords, trend_degree)
    n_trend = 0 if design is None else design.shape[1]
    if len(coords) < n_trend + 3:
        raise ValueError(f"need at least {n_trend + 3} data points to fit, got {len(coords)}")
    dist = cdist(coords, coords)
    if range_bounds_m is None:
        positive = dist[dist > 0]
        if positive.size == 0:
            raise ValueError("all data points are at the same place: the range cannot be fitted")
        range_bounds_m = (0.5 * float(positive.min()), 20.0 * float(dist.max()))
    lo, hi = (math.log(b) for b in range_bounds_m)
    eta_lo, eta_hi = (math.log(b) for b in ETA_BOUNDS)
    dz = None if depths is None else np.abs(np.subtract.outer(depths, depths))
    lik = _Likelihood(dist, data, kernel, design, dz)
    if dz is not None:
        assert vertical_bounds_m is not None
        return _fit_volume(lik, (lo, hi), vertical_bounds_m, description, method)

    def objective(x: np.ndarray) -> float:
        return -lik.profiled(float(x[0]), float(x[1]))

    # coarse search over (range, eta), then one local optimisation from the best point
    top = min(hi, math.log(5.0 * float(dist.max())))
    starts = [
        (lr, le)
        for lr in np.linspace(lo, max(top, lo), 8)
        for le in (math.log(1e-6), math.log(1e-3), math.log(1e-1))
    ]
    x0 = min(starts, key=lambda x: objective(np.array(x)))
    best = minimize(
        objective, np.array(x0), method="L-BFGS-B", bounds=[(lo, hi), (eta_lo, eta_hi)],
        options={"maxiter": 60},
    )
    assert best is not None
    range_m, eta = math.exp(best.x[0]), math.exp(best.x[1])
    sigma2 = lik.sigma2_hat(range_m, eta)
    at_bound = []
    if best.x[0] <= lo + 1e-3 or best.x[0] >= hi - 1e-3:
        at_bound.append("range_m")
    if best.x[1] <= eta_lo + 1e-3 or best.x[1] >= eta_hi - 1e-3:
        at_bound.append("noise_var_c2")
    return FitResult(
        kernel=kernel,
        variance_c2=sigma2,
        range_m=range_m,
        noise_var_c2=eta * sigma2,
        log_likelihood=lik.at(kernel, sigma2, range_m, eta * sigma2),
        default_log_likelihood=lik.at(
            "exponential", THESIS_VARIANCE_C2, THESIS_RANGE_M, THESIS_NOISE_VAR_C2
        ),
        n_points=len(coords),
        n_replicates=data.shape[1],
        description=description,
        method=method,
        converged=bool(best.success),
        at_bound=tuple(at_bound),
    )


def _fit_volume(lik: _Likelihood, log_range_bounds: tuple[float, float],
                vertical_bounds_m: tuple[float, float], description: str, method: str
                ) -> FitResult:
    """:func:`fit_hyperparameters` of a volume: ``(log range, log eta, log vertical range)``."""
    lo, hi = log_range_bounds
    vlo, vhi = (math.log(b) for b in vertical_bounds_m)
    eta_lo, eta_hi = (math.log(b) for b in ETA_BOUNDS)

    def objective(x: np.ndarray) -> float:
        lik.vertical_range_m = math.exp(x[2])
        return -lik.profiled(float(x[0]), float(x[1]))

    top = min(hi, math.log(5.0 * float(lik.dist_m.max())))
    starts = [np.array([lr, le, lv]) for lr in np.linspace(lo, max(top, lo), 6)
              for le in (math.log(1e-6), math.log(1e-2)) for lv in np.linspace(vlo, vhi, 4)]
    x0 = min(starts, key=objective)
    box = [(lo, hi), (eta_lo, eta_hi), (vlo, vhi)]
    best = minimize(objective, x0, method="L-BFGS-B", bounds=box, options={"maxiter": 60})
    x = best.x if objective(best.x) <= objective(x0) else x0
    lik.vertical_range_m = math.exp(x[2])
    range_m, eta = math.exp(x[0]), math.exp(x[1])
    sigma2 = lik.sigma2_hat(range_m, eta)
    names = ("range_m", "noise_var_c2", "vertical_range_m")
    at_bound = tuple(n for n, v, (b0, b1) in zip(names, x, box, strict=True)
                     if v <= b0 + 1e-3 or v >= b1 - 1e-3)
    default = lik.at("exponential", THESIS_VARIANCE_C2, THESIS_RANGE_M, THESIS_NOISE_VAR_C2)
    return FitResult(
        kernel=lik.kernel, variance_c2=sigma2, range_m=range_m, noise_var_c2=eta * sigma2,
        log_likelihood=lik.at(lik.kernel, sigma2, range_m, eta * sigma2),
        default_log_likelihood=default, n_points=lik.p, n_replicates=lik.r,
        description=description, method=method, converged=bool(best.success),
        at_bound=at_bound, vertical_range_m=lik.vertical_range_m,
    )


def helmert_contrasts(steps: np.ndarray) -> np.ndarray:
    """``n - 1`` orthonormal contrasts of ``n`` replicates along axis 0 (their mean removed).

    If the replicates are iid ``N(mu, C)`` with unknown ``mu``, the contrasts are iid ``N(0, C)``.
    """
    n = steps.shape[0]
    if n < 2:
        raise ValueError("need at least two time steps for anomalies")
    out = np.empty((n - 1, *steps.shape[1:]))
    for k in range(1, n):
        out[k - 1] = (steps[:k].sum(axis=0) - k * steps[k]) / math.sqrt(k * (k + 1))
    return out


def fit_from_time_steps(
    grid: MissionGrid,
    steps_c: np.ndarray,
    kernel: str = "exponential",
    method: str = "anomalies",
    **kwargs: object,
) -> FitResult:
    """Fit on the ocean model's time steps on the mission grid, ``(n_steps, nx, ny)``
    (``(n_steps, n_layers, nx, ny)`` on a grid of several layers: the vertical range is fitted
    too).

    ``"anomalies"``: the steps around their time mean (the prior's error);
    ``"trend"``: the time-mean field around a quadratic trend (the field's spatial structure).
    Cells that are land or NaN in any step are left out.
    """
    plane, depths, series = time_step_points(grid, steps_c)
    coords = grid.cell_coords_m()[plane]
    if depths is not None:
        kwargs.setdefault("depths_m", depths)
        kwargs.setdefault("vertical_bounds_m", vertical_range_bounds_m(grid.depths_m))
    steps = np.asarray(steps_c)
    if method == "anomalies":
        data = helmert_contrasts(series).T
        text = f"anomalies of {steps.shape[0]} time steps around their mean"
        kwargs.setdefault("trend_degree", None)
    elif method == "trend":
        data = series.mean(axis=0)
        kwargs.setdefault("trend_degree", 2)
        shape = {0: "a constant", 1: "a linear trend", 2: "a quadratic trend"}
        degree = kwargs["trend_degree"]
        text = (f"time-mean field around "
                f"{shape.get(degree, 'a trend') if isinstance(degree, int) else 'a trend'} (REML)")
    else:
        raise ValueError(f"method must be 'anomalies' or 'trend', got {method!r}")
    return fit_hyperparameters(
        coords, data, kernel, description=text, method=method, **kwargs  # type: ignore[arg-type]
    )


def fit_from_observations(
    grid: MissionGrid,
    observations: Sequence[Observation],
    prior_mean_c: np.ndarray | float,
    kernel: str = "exponential",
    **kwargs: object,
) -> FitResult:
    """Fit on observations' residuals from the prior mean (the data collected so far), all of
    depth layer 0 (the layer a one-layer map holds)."""
    prior = np.broadcast_to(np.asarray(prior_mean_c, dtype=float), grid.shape)
    cells, resid = [], []
    for obs in observations:
        if obs.layer != 0:
            raise ValueError(f"this fit is of one depth layer; observation {obs.sample_id!r} is "
                             f"of layer {obs.layer}")
        ix, iy = obs.cell
        if not grid.is_ocean((ix, iy)):
            raise ValueError(f"observation {obs.sample_id!r} at {obs.cell} is not a sea cell")
        cells.append(obs.cell)
        resid.append(float(obs.value_c) - float(prior[tuple(obs.cell)]))
    if len(cells) < 3:
        raise ValueError(f"need at least 3 observations to fit, got {len(cells)}")
    ix, iy = np.array(cells).T
    coords = np.column_stack(grid.cell_east_north_m(ix, iy))
    text = f"{len(cells)} observations around the prior mean"
    return fit_hyperparameters(
        coords, np.array(resid), kernel, description=text, method="observations",
        **kwargs,  # type: ignore[arg-type]
    )


def fit_for_prior(
    grid: MissionGrid,
    steps_c: np.ndarray,
    prior: str = "model-mean",
    kernel: str = "matern32",
    **kwargs: object,
) -> FitResult:
    """The fit that matches a mission's prior (``auvsampler.mission.mission_fields`` prior kinds).

    With the time-mean prior (``"model-mean"``) the GP describes that prior's error, so it is
    fitted on the steps' anomalies; with a ``"flat"`` prior it describes the field around a
    constant, so it is fitted on the time-mean field with a constant mean (REML).
    """
    if prior == "model-mean":
        return fit_from_time_steps(grid, steps_c, kernel, "anomalies", **kwargs)
    if prior == "flat":
        kwargs.setdefault("trend_degree", 0)
        return fit_from_time_steps(grid, steps_c, kernel, "trend", **kwargs)
    raise ValueError(f"prior must be 'model-mean' or 'flat', got {prior!r}")
