"""What observing would remove from a GP posterior: exact variance and sd reductions.

Each function reads a backend's posterior (``var``, ``sq_colsum``, ``cov_rows`` of the state
vector, one entry per sea cell) and changes nothing. Noise variances are in C^2 and already
checked by the caller; per-cell results are state vectors (scatter with
:meth:`~auvsampler.gp.cells.OceanCells.to_grid`).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular

from auvsampler.gp.dense import DenseBackend, observation_cholesky
from auvsampler.gp.factor import FactorBackend

Backend = DenseBackend | FactorBackend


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


def path_sd_reduction(state: Backend, idx: np.ndarray, noise_var_c2: float) -> float:
    """Summed sd (C) removed by observing the state indices ``idx`` jointly:
    ``sum_k sd_k - sqrt(sd_k^2 - [S_kP (S_PP + R)^-1 S_Pk])``."""
    if idx.size == 0:
        return 0.0
    s_p = state.cov_rows(idx)
    chol = observation_cholesky(s_p[:, idx], np.full(idx.size, noise_var_c2))
    w = solve_triangular(chol, s_p, lower=True, check_finite=False)
    var = np.maximum(state.var, 0.0)
    left = np.sqrt(np.maximum(var - np.einsum("ij,ij->j", w, w), 0.0))
    return float(np.sqrt(var).sum() - left.sum())


def path_variance_reduction(state: Backend, idx: np.ndarray, noise_var_c2: float) -> float:
    """Total variance (C^2) removed by observing the state indices ``idx`` (repeats count
    again) jointly: ``tr((S_PP + R)^-1 S_P: S_:P)``."""
    if idx.size == 0:
        return 0.0
    s_p = state.cov_rows(idx)
    a = s_p[:, idx]
    a.flat[:: idx.size + 1] += noise_var_c2
    try:
        np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        # raises, naming the reason
        observation_cholesky(s_p[:, idx], np.full(idx.size, noise_var_c2))
    gram = s_p @ s_p.T
    return float(np.trace(np.linalg.solve(a, gram)))
