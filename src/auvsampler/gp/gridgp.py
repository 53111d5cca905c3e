"""The grid Gaussian process each vehicle carries (implements ``auvsampler.model.MapModel``).

The model is a GP over the sea cells of a :class:`~auvsampler.grid.MissionGrid` with a prior
mean per cell and a stationary kernel of distance in metres. Land cells are not part of it:
every per-cell output is NaN there and observing one is an error.

On a one-layer grid, or without ``vertical_range_m``, it maps the grid's first layer: per-cell
outputs are ``(nx, ny)`` and an observation of another layer is refused. With
``vertical_range_m`` on a grid of several depth layers it maps the volume: the state is
every sea cell of ``grid.layer_ocean``, the covariance is separable (the horizontal kernel
times the layers' correlation of practical range ``vertical_range_m``, see
:mod:`auvsampler.gp.vertical`), per-cell outputs are ``grid.volume_shape``
``(n_layers, nx, ny)`` with NaN on each layer's land, an observation of layer ``k`` conditions
cell ``(k, ix, iy)``, and one on that layer's land or of a layer the grid lacks is refused.
A volume defers the posterior update: observations are validated and recorded at once and
folded into the posterior in blocks of ``VOLUME_UPDATE_BLOCK`` when the map is next read (the
same exact posterior, computed by matrix-matrix products instead of one matrix-vector product
per observation).

Observations are assimilated sequentially (exact block updates of the posterior); the result
equals the batch posterior of the thesis (eqs. 2.2-2.3) on the same data. Each observation's
``sample_id`` is remembered: one already held is ignored, so data received twice from a peer
changes nothing. Several observations of one cell (different ids) are fine.

Ageing (optional, off by default): with ``ageing_rate_c2_per_s = r`` an observation taken at
``time_s = t`` counts with noise variance ``noise_var_c2 + r * max(0, T - t)`` where ``T`` is the
model's reference time, set by :meth:`GridGP.set_time`. Until ``set_time`` is first called,
ages are zero. ``set_time`` re-assimilates every held observation against the new ``T``
(cost of one batch solve); new observations are assimilated against the current ``T``.

A model is not thread-safe: use it from one thread at a time (hand another thread a
:meth:`GridGP.copy`). Its per-cell outputs and reductions are in :mod:`auvsampler.gp.queries`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from auvsampler.gp.cells import OceanCells
from auvsampler.gp.dense import DenseBackend
from auvsampler.gp.factor import FactorBackend
from auvsampler.gp.kernels import Kernel
from auvsampler.gp.queries import PATH_PREFIXES, MapQueries, finite_number
from auvsampler.gp.reductions import Backend
from auvsampler.gp.vertical import vertical_correlation
from auvsampler.gp.volume_backend import CONVOLUTION_COST_ROWS, VolumeBackend
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation

#: ``backend="auto"`` is dense on grids of at most this many sea cells and factor above. Dense
#: keeps every covariance row at hand, which the look-ahead planner's many path evaluations
#: need; the factor backend would recompute each row in ``O(m n)``.
AUTO_DENSE_MAX_CELLS = 10_000

#: Observations are assimilated in blocks of at most this many (one rank-k update each). A
#: block's temporaries are a few ``(k, n)`` arrays (0.6 MB each at 2 500 cells): a learning GP's
#: rebuild after a refit, which takes every observation at once, stays small.
UPDATE_BLOCK = 32

#: A volume's pending observations are folded into its posterior this many at a time.
VOLUME_UPDATE_BLOCK = 128

BACKENDS = ("auto", "dense", "factor")

#: A backend :class:`GridGP` also takes: the posterior from ``L^-1`` alone (``4 m^2`` bytes,
#: :mod:`~auvsampler.gp.volume_backend`) on one layer too, where every covariance row costs a
#: convolution; for a map read for its mean and sd only (no planner), on a large area.
INVERSE_BACKEND = "inverse"


#: How far outside the measured columns' hull edges (in cells) a cell still counts as inside:
#: cells on an edge are inside, whatever the floating-point round-off of its equation.
HULL_TOLERANCE = 1e-9


class GridGP(MapQueries):
    """Gaussian process over the sea cells of a mission grid, updated one observation at a time.

    Parameters
    ----------
    grid:
        The mission grid; its land cells are excluded from the model.
    prior_mean_c:
        Prior mean in degrees Celsius, shape ``(nx, ny)`` (``(n_layers, nx, ny)`` on a grid of
        several layers; values on land are ignored) or a scalar for a flat prior.
    kernel:
        Prior covariance, a :class:`~auvsampler.gp.kernels.Kernel` of distance in metres.
    backend:
        ``"dense"`` (full covariance matrix, ``8 n^2`` bytes, constant cost per observation),
        ``"factor"`` (observation-space Cholesky factor, ``8 m n`` bytes, ``O(m n)`` per
        observation, no ``n x n`` matrix; on a volume ``4 m^2`` bytes,
        :mod:`~auvsampler.gp.volume_backend`), ``"inverse"`` (that volume backend on one
        layer too: ``4 m^2`` bytes, a convolution per covariance row; for a map no planner
        reads) or ``"auto"``: dense on grids of at most ``AUTO_DENSE_MAX_CELLS`` sea cells,
        factor above and on every grid of several layers (dense refuses volumes of more than
        ``AUTO_DENSE_MAX_CELLS`` sea cells). All are exact and agree to round-off;
        :attr:`backend` names the one in use (``"factor"`` for ``"inverse"``).
    ageing_rate_c2_per_s:
        ``None`` (default) for a static ocean; otherwise the growth of an observation's noise
        variance with its age, in C^2 per second (see :meth:`set_time`).
    amplitude:
        ``None`` (default) for a stationary prior; otherwise a positive ``(nx, ny)`` array ``a``
        that scales the prior covariance to ``a_i a_j k(d_ij)`` (more prior variance where the
        field is expected to vary more; see :mod:`auvsampler.gp.amplitude`); on several layers
        the same for every layer.
    vertical_range_m:
        Practical range of the correlation between depth layers, metres: on a grid of several
        layers the model maps the volume. ``None`` (default), or a one-layer grid: it maps the
        first layer alone.
    """

    def __init__(
        self,
        grid: MissionGrid,
        prior_mean_c: np.ndarray | float,
        kernel: Kernel,
        backend: str = "auto",
        ageing_rate_c2_per_s: float | None = None,
        amplitude: np.ndarray | None = None,
        vertical_range_m: float | None = None,
        bound_mean: bool = False,
        departure_exponent: float = 0.0,
    ) -> None:
        if not isinstance(grid, MissionGrid):
            raise ValueError(f"grid must be a MissionGrid, got {type(grid).__name__}")
        if not callable(kernel) or not all(hasattr(kernel, a) for a in ("variance_c2", "range_m")):
            raise ValueError(
                f"kernel must be a Kernel (callable with variance_c2 and range_m), got {kernel!r}"
            )
        self.grid = grid
        self.kernel = kernel
        self.vertical_range_m: float | None = None
        vertical = None
        if grid.n_layers > 1 and vertical_range_m is not None:
            self.vertical_range_m = finite_number("vertical_range_m", vertical_range_m)
            vertical = vertical_correlation(kernel, grid.depths_m, self.vertical_range_m)
        self._cells = OceanCells(grid, amplitude, vertical)
        if self._cells.n == 0:
            raise ValueError("the grid has no sea cells: nothing to model")
        self._prior_mean = self._check_prior_mean(prior_mean_c)
        if backend not in (*BACKENDS, INVERSE_BACKEND):
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)} or "
                             f"{INVERSE_BACKEND}, got {backend!r}")
        self.backend_requested = backend
        if ageing_rate_c2_per_s is not None:
            rate = finite_number("ageing_rate_c2_per_s", ageing_rate_c2_per_s)
            if rate < 0:
                raise ValueError(f"ageing_rate_c2_per_s must be >= 0, got {rate}")
            ageing_rate_c2_per_s = rate
        self.ageing_rate_c2_per_s = ageing_rate_c2_per_s
        volume = self._cells.n_layers > 1
        if volume and backend == "dense" and self._cells.n > AUTO_DENSE_MAX_CELLS:
            raise ValueError(
                f"the dense backend holds an n x n matrix: a volume of {self._cells.n} sea cells "
                f"({8e-9 * self._cells.n**2:.1f} GB) is above its limit of "
                f"{AUTO_DENSE_MAX_CELLS}; use backend 'factor' or 'auto'")
        dense = backend == "dense" or (
            backend == "auto" and not volume and self._cells.n <= AUTO_DENSE_MAX_CELLS
        )
        self._defer = volume
        self._n_pending = 0  # trailing held observations not yet in the posterior
        self._state: Backend
        if dense:
            self._state = DenseBackend(self._cells, kernel, self._prior_mean)
        elif volume:
            self._state = VolumeBackend(self._cells, kernel, self._prior_mean)
        elif backend == INVERSE_BACKEND:
            # one layer: the rows of V are kept while a product with them costs less than
            # the convolution that replaces it
            self._state = VolumeBackend(
                self._cells, kernel, self._prior_mean,
                row_budget_bytes=8 * self._cells.n * CONVOLUTION_COST_ROWS)
        else:
            self._state = FactorBackend(self._cells, kernel, self._prior_mean)
        self._time_s: float | None = None
        self._obs: list[Observation] = []
        self._obs_index: list[int] = []
        self._ids: set[str] = set()
        self._loglik_terms = np.zeros(2)  # (sum z^2, sum log diag L)
        self._cache: dict[str, object] = {}
        self.bound_mean = bool(bound_mean)
        exponent = finite_number("departure_exponent", departure_exponent)
        if exponent < 0:
            raise ValueError(f"departure_exponent must be >= 0, got {exponent}")
        self.departure_exponent = exponent
        self._prior_var = self._cells.prior_variance(kernel) if exponent else None

    def _mean_state(self) -> np.ndarray:
        """The posterior mean. With ``departure_exponent`` ``g > 0`` its departure from the
        prior mean at each cell outside the measured area (:meth:`inside_measured_area`) is
        scaled by ``s ** g``, ``s`` the share of the cell's prior variance the observations
        removed (:meth:`certainty_share`); with ``bound_mean`` it is then kept within the
        departures measured (see :meth:`measured_departure_bounds_c`)."""
        mean = self._posterior.mean
        if not self._obs:
            return mean
        if self.departure_exponent:
            mean = self._prior_mean + (mean - self._prior_mean) * self._departure_scale()
        if not self.bound_mean:
            return mean
        lo, hi = self.measured_departure_bounds_c()
        return self._prior_mean + np.clip(mean - self._prior_mean, lo, hi)

    def certainty_share(self) -> np.ndarray:
        """Per state cell, the share of its prior variance the observations removed,
        ``1 - posterior variance / prior variance`` in [0, 1]."""
        prior_var = (self._prior_var if self._prior_var is not None
                     else self._cells.prior_variance(self.kernel))
        return np.clip(1.0 - self._posterior.var / prior_var, 0.0, 1.0)

    def _departure_scale(self) -> np.ndarray:
        """1 inside the measured area (:meth:`inside_measured_area`), the certainty share to
        the power ``departure_exponent`` outside it."""
        scale = self.certainty_share() ** self.departure_exponent
        return np.where(self.inside_measured_area(), 1.0, scale)

    def inside_measured_area(self) -> np.ndarray:
        """Per state cell, whether its column lies in the convex hull of the columns measured
        (the measured columns themselves when they are fewer than three or in a line)."""
        cells = self._cells
        held = np.unique(cells.plane[np.asarray(self._obs_index, np.intp)])
        inside = np.isin(cells.plane, held)
        if held.size < 3:
            return inside
        from scipy.spatial import ConvexHull, QhullError

        hx, hy = np.divmod(held, self.grid.ny)
        try:
            hull = ConvexHull(np.column_stack([hx, hy]).astype(float))
        except QhullError:  # in a line: no area
            return inside
        # inside (or on) every edge: a . (ix, iy) + b <= 0 for each edge's outward normal a
        normal, offset = hull.equations[:, :2], hull.equations[:, 2]
        side = normal @ np.vstack([cells.ix, cells.iy]).astype(float) + offset[:, None]
        return inside | (side <= HULL_TOLERANCE).all(axis=0)

    def measured_departure_bounds_c(self) -> tuple[float, float]:
        """``(min(0, lowest), max(0, highest))`` of the held observations' departures from
        the prior mean at their cells, C ((0, 0) with none held)."""
        if not self._obs:
            return 0.0, 0.0
        values = np.fromiter((o.value_c for o in self._obs), float, len(self._obs))
        departures = values - self._prior_mean[np.asarray(self._obs_index, np.intp)]
        return min(0.0, float(departures.min())), max(0.0, float(departures.max()))

    def _check_prior_mean(self, prior_mean_c: np.ndarray | float) -> np.ndarray:
        arr = np.asarray(prior_mean_c, dtype=float)
        shape = self._cells.shape
        if arr.ndim == 0:
            arr = np.full(shape, float(arr))
        if arr.shape != shape:
            axes = "(nx, ny)" if len(shape) == 2 else "(n_layers, nx, ny)"
            raise ValueError(f"prior_mean_c has shape {arr.shape}, the grid needs {shape} {axes}")
        sea = arr.ravel()[self._cells.flat]
        bad = ~np.isfinite(sea)
        if bad.any():
            at = int(np.argmax(bad))
            cell: object = (int(self._cells.ix[at]), int(self._cells.iy[at]))
            if len(shape) == 3:
                cell = f"{cell} of layer {int(self._cells.layer[at])}"
            raise ValueError(
                f"prior_mean_c is not finite on {int(bad.sum())} sea cell(s), e.g. {cell}"
            )
        return sea.copy()

    # -- observations ------------------------------------------------------------------------
    @property
    def n_observations(self) -> int:
        return len(self._obs)

    @property
    def observations(self) -> list[Observation]:
        """Observations held, in assimilation order (a new list)."""
        return list(self._obs)

    def has(self, sample_id: str) -> bool:
        """Whether an observation with this id has been assimilated."""
        return sample_id in self._ids

    def _validate(self, obs: object) -> int:
        if not isinstance(obs, Observation):
            raise ValueError(f"expected an auvsampler.model.Observation, got {type(obs).__name__}")
        sid = obs.sample_id
        if not isinstance(sid, str) or not sid:
            raise ValueError(f"observation sample_id must be a non-empty string, got {sid!r}")
        try:
            idx = (self._cells.state_index(obs.cell, obs.layer) if self._defer
                   else self._cells.state_index(obs.cell))
        except ValueError as exc:
            raise ValueError(f"observation {sid!r}: {exc}") from None
        if not self._defer and obs.layer != 0:
            raise ValueError(f"this map has one depth layer; observation {sid!r} is of layer "
                             f"{obs.layer!r} (layer 0 is at {self.grid.depths_m[0]:g} m)")
        finite_number(f"observation {sid!r} value_c", obs.value_c)
        finite_number(f"observation {sid!r} time_s", obs.time_s)
        noise = finite_number(f"observation {sid!r} noise_var_c2", obs.noise_var_c2)
        if noise <= 0:
            raise ValueError(f"observation {sid!r} noise_var_c2 must be > 0, got {noise}")
        return idx

    def _noise(self, observations: Sequence[Observation]) -> np.ndarray:
        r = np.array([o.noise_var_c2 for o in observations], dtype=float)
        if self.ageing_rate_c2_per_s and self._time_s is not None:
            age_s = self._time_s - np.array([o.time_s for o in observations], dtype=float)
            r += self.ageing_rate_c2_per_s * np.maximum(age_s, 0.0)
        return r

    def _apply(self, observations: list[Observation], idx: list[int]) -> None:
        if self._defer:
            self._obs.extend(observations)
            self._obs_index.extend(idx)
            self._ids.update(o.sample_id for o in observations)
            self._n_pending += len(observations)
            self._cache.clear()
            return
        for start in range(0, len(observations), UPDATE_BLOCK):
            chunk = observations[start : start + UPDATE_BLOCK]
            cidx = np.asarray(idx[start : start + UPDATE_BLOCK], dtype=np.intp)
            y = np.array([o.value_c for o in chunk], dtype=float)
            terms = self._state.update(cidx, y, self._noise(chunk))
            self._loglik_terms += [float(terms[0] @ terms[0]), float(terms[1].sum())]
            self._obs.extend(chunk)
            self._obs_index.extend(cidx.tolist())
            self._ids.update(o.sample_id for o in chunk)
            self._cache.clear()

    def _flush(self) -> None:
        """Fold the pending observations into the posterior. If their covariance is not
        positive definite the ones not folded in are dropped and ValueError is raised."""
        start = len(self._obs) - self._n_pending
        for lo in range(start, len(self._obs), VOLUME_UPDATE_BLOCK):
            chunk = self._obs[lo : lo + VOLUME_UPDATE_BLOCK]
            cidx = np.asarray(self._obs_index[lo : lo + len(chunk)], dtype=np.intp)
            y = np.array([o.value_c for o in chunk], dtype=float)
            try:
                terms = self._state.update(cidx, y, self._noise(chunk))
            except ValueError:
                self._ids.difference_update(o.sample_id for o in self._obs[lo:])
                del self._obs[lo:], self._obs_index[lo:]
                self._n_pending = 0
                self._cache.clear()
                raise
            self._loglik_terms += [float(terms[0] @ terms[0]), float(terms[1].sum())]
            self._n_pending -= len(chunk)

    @property
    def _posterior(self) -> Backend:
        """The backend with every held observation folded in."""
        if self._n_pending:
            self._flush()
        return self._state

    @property
    def backend(self) -> str:
        """The backend in use now, ``"dense"`` or ``"factor"``."""
        return self._state.name

    def assimilate(self, observations: Iterable[Observation]) -> int:
        """Condition the model on new observations; returns how many were new.

        Observations whose ``sample_id`` is already held (or repeated within the call) are
        skipped. Every observation is validated before any is assimilated: an observation on
        land (of its layer), off the grid, of a depth layer the map lacks, or with a non-finite
        value or non-positive noise raises ValueError and leaves the model unchanged.
        """
        if isinstance(observations, Observation):
            observations = [observations]
        new: list[Observation] = []
        idx: list[int] = []
        seen: set[str] = set()
        for obs in observations:
            i = self._validate(obs)
            if obs.sample_id in self._ids or obs.sample_id in seen:
                continue
            seen.add(obs.sample_id)
            new.append(obs)
            idx.append(i)
        if new:
            self._apply(new, idx)
        return len(new)

    # -- time and ageing -------------------------------------------------------------------
    @property
    def time_s(self) -> float | None:
        """Reference time for ageing (``None`` until :meth:`set_time` is called)."""
        return self._time_s

    def set_time(self, time_s: float) -> None:
        """Set the reference time; with ageing on, re-weight every observation by its age.

        With ageing off this only records the time. With ageing on and a new time, the model
        returns to the prior and re-assimilates all held observations with noise variance
        ``noise_var_c2 + ageing_rate_c2_per_s * max(0, time_s - obs.time_s)``.
        """
        t = finite_number("time_s", time_s)
        changed = t != self._time_s
        self._time_s = t
        if changed and self.ageing_rate_c2_per_s and self._obs:
            held, held_idx = self._obs, self._obs_index
            self._state.reset()
            self._obs, self._obs_index, self._ids = [], [], set()
            self._n_pending = 0
            self._loglik_terms = np.zeros(2)
            self._cache.clear()
            self._apply(held, held_idx)

    def effective_noise_var_c2(self) -> np.ndarray:
        """Noise variance each held observation counts with now (ageing included), C^2."""
        return self._noise(self._obs)

    # -- the posterior ---------------------------------------------------------------------
    def log_marginal_likelihood(self) -> float:
        """Log density of the held observations under the prior GP (with their current noise)."""
        self._posterior  # noqa: B018 - folds pending observations into the terms
        sq, logdet_half = self._loglik_terms
        return float(-0.5 * sq - logdet_half - 0.5 * len(self._obs) * math.log(2.0 * math.pi))

    def covariance_matrix(self) -> np.ndarray:
        """Posterior covariance of the sea cells (``n x n``, state order = ascending flat index
        of the sea cells). Builds an ``n x n`` array: meant for small grids and checks."""
        return self._posterior.covariance()

    @property
    def amplitude(self) -> np.ndarray | None:
        """The prior covariance's per-cell amplitude, ``(nx, ny)`` with NaN on land (of layer 0
        on a volume, where it is the same for every layer), or None."""
        c = self._cells
        if c.amplitude is None:
            return None
        if c.n_layers == 1:
            return c.to_grid(c.amplitude)
        out = np.full(self.grid.shape, np.nan)
        out[c.ix, c.iy] = c.amplitude
        out[self.grid.land] = np.nan
        return out

    @property
    def n_sea_cells(self) -> int:
        return self._cells.n

    def nbytes(self) -> int:
        """Approximate memory held by the model's state, bytes."""
        return self._state.nbytes()

    # -- copies ------------------------------------------------------------------------------
    def copy(self) -> GridGP:
        """An independent copy: assimilating into one never changes the other."""
        new = object.__new__(GridGP)
        new.__dict__.update(self.__dict__)
        new._state = self._state.copy()
        new._obs = list(self._obs)
        new._obs_index = list(self._obs_index)
        new._ids = set(self._ids)
        new._loglik_terms = self._loglik_terms.copy()
        # cached arrays are never mutated, only replaced; the shared path reductions grow and
        # read this model's posterior, so a copy starts its own
        new._cache = {k: v for k, v in self._cache.items() if k != PATH_PREFIXES}
        return new

    def __repr__(self) -> str:
        layers = "" if self.grid.n_layers == 1 else f"x{self.grid.n_layers} layers"
        return (
            f"GridGP({self.grid.nx}x{self.grid.ny}{layers} grid, {self._cells.n} sea cells, "
            f"{self.kernel!r}, backend={self.backend!r}, {len(self._obs)} observations)"
        )
