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
