"""What observing would remove from a GP posterior: exact variance and sd reductions.

Each function reads a backend's posterior (``var``, ``sq_colsum``, ``cov_rows`` of the state
vector, one entry per sea cell) and changes nothing. Noise variances are in C^2 and already
checked by the caller; per-cell results are state vectors (scatter with
:meth:`~auvsampler.gp.cells.OceanCells.to_grid`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import solve_triangular

from auvsampler.gp.dense import DenseBackend, observation_cholesky
from auvsampler.gp.factor import FactorBackend
from auvsampler.gp.volume_backend import VolumeBackend

Backend = DenseBackend | FactorBackend | VolumeBackend


def cell_variance_reduction(state: Backend, noise_var_c2: float) -> np.ndarray:
    """Per sea cell: total variance (C^2) one observation there removes,
    ``sum_k S_ki^2 / (S_ii + noise)``."""
    q = state.sq_colsum()
    denom = np.maximum(state.var, 0.0) + noise_var_c2
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(denom > 0, q / denom, 0.0)


def cell_sd_reduction(state: Backend, noise_var_c2: float, chunk_rows: int) -> np.ndarray:
    """Per sea cell: summed sd (C) one observation there removes,
    ``sum_k sd_k - sqrt(sd_k^2 - S_ki^2 / (S_ii + noise))``, ``chunk_rows`` rows at a time."""
    var = np.maximum(state.var, 0.0)
    sd = np.sqrt(var)
    n = var.size
    out = np.empty(n)
    for start in range(0, n, chunk_rows):
        idx = np.arange(start, min(start + chunk_rows, n))
        rows = state.cov_rows(idx)  # (k, n): S_ik
        denom = var[idx] + noise_var_c2
        with np.errstate(divide="ignore", invalid="ignore"):
            drop = np.where(denom[:, None] > 0, rows * rows / denom[:, None], 0.0)
        left = np.sqrt(np.maximum(var[None, :] - drop, 0.0))
        out[idx] = (sd[None, :] - left).sum(axis=1)
    return out


def path_sd_reductions(state: Backend, paths: Sequence[np.ndarray], noise_var_c2: float
                       ) -> list[float]:
    """Summed sd (C) removed by observing each path's state indices jointly:
    ``sum_k sd_k - sqrt(sd_k^2 - [S_kP (S_PP + R)^-1 S_Pk])``."""
    var = np.maximum(state.var, 0.0)
    total_sd = float(np.sqrt(var).sum())
    rows, places = _union_rows(state, paths)
    out = []
    for idx, at in zip(paths, places, strict=True):
        if idx.size == 0:
            out.append(0.0)
            continue
        s_p = rows[at]
        chol = observation_cholesky(s_p[:, idx], np.full(idx.size, noise_var_c2))
        w = solve_triangular(chol, s_p, lower=True, check_finite=False)
        left = np.sqrt(np.maximum(var - np.einsum("ij,ij->j", w, w), 0.0))
        out.append(total_sd - float(left.sum()))
    return out


def path_variance_reductions(state: Backend, paths: Sequence[np.ndarray], noise_var_c2: float
                             ) -> list[float]:
    """Total variance (C^2) removed by observing each path's state indices (repeats count
    again) jointly: ``tr((S_PP + R)^-1 S_P: S_:P)``."""
    rows, places = _union_rows(state, paths)
    gram = rows @ rows.T
    out = []
    for idx, at in zip(paths, places, strict=True):
        if idx.size == 0:
            out.append(0.0)
            continue
        # (at[:, None], idx) indexes as np.ix_(at, idx) does, without its per-call cost
        a = rows[at[:, None], idx]
        a.flat[:: idx.size + 1] += noise_var_c2
        try:
            np.linalg.cholesky(a)
        except np.linalg.LinAlgError:
            # raises, naming the reason
            observation_cholesky(rows[at[:, None], idx], np.full(idx.size, noise_var_c2))
        out.append(float(np.trace(np.linalg.solve(a, gram[at[:, None], at]))))
    return out


def _union_rows(state: Backend, paths: Sequence[np.ndarray]
                ) -> tuple[np.ndarray, list[np.ndarray]]:
    """The covariance rows ``S[u, :]`` of every index ``u`` of any path, read once (the cost
    of a read is mostly a pass over the posterior's factor, whatever the number of rows), and
    each path's places among them."""
    union = np.unique(np.concatenate([np.zeros(0, np.intp), *paths])).astype(np.intp)
    rows = state.cov_rows(union) if union.size else np.zeros((0, state.var.size))
    return rows, [np.searchsorted(union, idx) for idx in paths]


class PathPrefixes:
    """Joint reductions of the paths a planner grows leg by leg, on one posterior.

    A path observed jointly is whitened: ``W = L^-1 S_P:`` (``L`` the Cholesky factor of
    ``S_PP + R``), and its variance reduction is ``||W||_F^2``, the variance it leaves at cell
    ``k`` ``S_kk - sum_i W_ik^2``. Appending cells ``N`` extends the factor by one block, so
    the reductions of a base path followed by every prefix of each of its legs come from the
    base's ``W``, the legs' covariance rows (read together) and ``q x p x n`` multiply-adds
    (``q`` leg cells, ``p`` base cells) instead of a solve per path. The results equal
    :func:`path_variance_reductions` and :func:`path_sd_reductions` to round-off. Valid only
    while the posterior does not change (a model keeps one until its next update).
    """

    def __init__(self, state: Backend) -> None:
        self._state = state
        self._var = np.maximum(state.var, 0.0)
        self._total_sd = float(np.sqrt(self._var).sum())

    def _whitened(self, base: np.ndarray, noise_var_c2: float) -> np.ndarray:
        """``W`` of a base path, ``(p, n)``."""
        if base.size == 0:
            return np.zeros((0, self._var.size))
        return _whiten(self._state.cov_rows(base), base, noise_var_c2)

    def _leg_rows(self, base: np.ndarray, legs: Sequence[np.ndarray], noise_var_c2: float
                  ) -> tuple[np.ndarray, list[np.ndarray]]:
        """The base's ``W`` and each leg's rows of its extension, ``(q, n)``: the leg's cells
        whitened against the base's and each other in leg order."""
        w = self._whitened(base, noise_var_c2)
        every = np.concatenate([np.zeros(0, np.intp), *legs]).astype(np.intp)
        if every.size == 0:
            return w, [np.zeros((0, self._var.size)) for _ in legs]
        rows = self._state.cov_rows(every)
        if w.shape[0]:
            rows -= w[:, every].T @ w  # S_N: given the base's observations
        out, start = [], 0
        for leg in legs:
            part = rows[start : start + leg.size]
            start += leg.size
            out.append(_whiten(part, leg, noise_var_c2) if leg.size else part)
        return w, out

    def variance(self, base: np.ndarray, legs: Sequence[np.ndarray], noise_var_c2: float
                 ) -> list[list[float]]:
        """Variance reduction (C^2) of ``base`` followed by each prefix of each leg (state
        indices, none repeated): ``out[i][j]`` is that of ``base`` and ``legs[i][:j + 1]``."""
        w, new = self._leg_rows(base, legs, noise_var_c2)
        start = float(np.einsum("ij,ij->", w, w))
        return [(start + np.cumsum(np.einsum("ij,ij->i", rows, rows))).tolist()
                for rows in new]

    def sd(self, base: np.ndarray, legs: Sequence[np.ndarray], noise_var_c2: float
           ) -> list[list[float]]:
        """Summed sd reduction (C) of ``base`` followed by each prefix of each leg."""
        w, new = self._leg_rows(base, legs, noise_var_c2)
        left_by_base = self._var - np.einsum("ij,ij->j", w, w)
        out = []
        for rows in new:
            left = left_by_base.copy()
            values = []
            for row in rows:
                left -= row * row
                values.append(self._total_sd - float(np.sqrt(np.maximum(left, 0.0)).sum()))
            out.append(values)
        return out


def _whiten(rows: np.ndarray, idx: np.ndarray, noise_var_c2: float) -> np.ndarray:
    """``L^-1 rows`` with ``L`` the Cholesky factor of ``rows[:, idx] + noise``: a few
    observations' covariance rows whitened. The small inverse times the wide rows is one BLAS
    product (a triangular solve with ``n`` right-hand sides is several times slower)."""
    a = rows[:, idx]
    a.flat[:: idx.size + 1] += noise_var_c2
    try:
        chol = np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        observation_cholesky(rows[:, idx], np.full(idx.size, noise_var_c2))  # names why
        raise ValueError("the observations' covariance is not positive definite") from None
    return np.linalg.inv(chol) @ rows
