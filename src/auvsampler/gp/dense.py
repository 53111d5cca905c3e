"""Dense backend: the full posterior covariance of the sea cells, updated in place.

Memory ``8 n^2`` bytes (2 500 cells: 50 MB; 10 000 cells: 800 MB). Assimilating a block of ``k``
observations costs one BLAS rank-``k`` update of the ``n x n`` matrix (``dger`` for ``k = 1``,
``dgemm`` otherwise, both writing into the matrix) - independent of how many observations the
model already holds.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import blas, cholesky, solve_triangular

from auvsampler.gp.cells import OceanCells
from auvsampler.gp.kernels import Kernel


def observation_cholesky(s_jj: np.ndarray, noise_var_c2: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of ``S_JJ + diag(noise)``; ValueError if not positive definite."""
    c = s_jj + np.diag(noise_var_c2)
    try:
        return cholesky(c, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        raise ValueError(
            "the observations' covariance is not positive definite (noise variances too small "
            "for observations of the same cell?)"
        ) from None


def whiten(chol: np.ndarray, rows: np.ndarray, resid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(L^-1 rows, L^-1 resid)`` for a small lower-triangular ``L`` (``k x k``).

    ``L^-1`` is formed explicitly (``k`` is at most a block of observations) so the wide
    ``(k, n)`` product is one BLAS matrix product instead of a triangular solve.
    """
    if chol.shape[0] == 1:
        return rows / chol[0, 0], resid / chol[0, 0]
    inv = solve_triangular(chol, np.eye(chol.shape[0]), lower=True, check_finite=False)
    return inv @ rows, inv @ resid


def subtract_gram(cov: np.ndarray, a: np.ndarray) -> None:
    """``cov -= a.T @ a`` in place for a C-ordered ``(n, n)`` ``cov`` and ``(k, n)`` ``a``.

    BLAS writes straight into ``cov`` (through its Fortran-ordered transpose; the update is
    symmetric), so no ``n x n`` temporary is made.
    """
    ct = cov.T
    if a.shape[0] == 1:
        res = blas.dger(-1.0, a[0], a[0], a=ct, overwrite_a=True)
    else:
        res = blas.dgemm(-1.0, a.T, a.T, beta=1.0, c=ct, trans_b=True, overwrite_c=True)
    if not np.shares_memory(res, cov):  # pragma: no cover - BLAS copied after all
        cov[...] = res.T


class DenseBackend:
    """Posterior ``(mean, S)`` over ``n`` sea cells with ``S`` stored as a dense matrix."""

    name = "dense"

    def __init__(self, cells: OceanCells, kernel: Kernel, prior_mean: np.ndarray) -> None:
        self.cells = cells
        self.kernel = kernel
        self.prior_mean = prior_mean
        self.reset()

    def reset(self) -> None:
        """Back to the prior (the covariance is rebuilt from the kernel)."""
        self.mean = self.prior_mean.copy()
        self.cov = self.cells.kernel_matrix(self.kernel)
        self._sq_colsum: np.ndarray | None = None

    @property
    def var(self) -> np.ndarray:
        return np.diagonal(self.cov)

    def update(self, idx: np.ndarray, y: np.ndarray, noise_var_c2: np.ndarray) -> np.ndarray:
        """Condition on ``y`` observed at state indices ``idx``; returns the whitened innovations
        and the log-diagonal of their Cholesky factor, stacked as a ``(2, k)`` array."""
        s_j = self.cov[idx]  # (k, n) rows = columns, by symmetry
        chol = observation_cholesky(s_j[:, idx], noise_var_c2)
        a, innov = whiten(chol, s_j, y - self.mean[idx])
        self.mean += a.T @ innov
        subtract_gram(self.cov, a)
        self._sq_colsum = None
        return np.vstack([innov, np.log(np.diag(chol))])

    def cov_rows(self, idx: np.ndarray) -> np.ndarray:
        """Posterior covariance rows ``S[idx, :]`` (a copy)."""
        return self.cov[np.asarray(idx, dtype=np.intp)]

    def sq_colsum(self, chunk_rows: int = 256) -> np.ndarray:
        """``sum_k S[k, i]^2`` for every cell (cached until the next update)."""
        if self._sq_colsum is None:
            out = np.zeros(self.cells.n)
            for start in range(0, self.cells.n, chunk_rows):
                block = self.cov[start : start + chunk_rows]
                out += np.einsum("ij,ij->j", block, block)
            self._sq_colsum = out
        return self._sq_colsum

    def covariance(self) -> np.ndarray:
        """The posterior covariance matrix (a copy)."""
        return self.cov.copy()

    def copy(self) -> DenseBackend:
        new = object.__new__(DenseBackend)
        new.cells = self.cells
        new.kernel = self.kernel
        new.prior_mean = self.prior_mean
        new.mean = self.mean.copy()
        new.cov = self.cov.copy()
        new._sq_colsum = None if self._sq_colsum is None else self._sq_colsum.copy()
        return new

    def nbytes(self) -> int:
        return int(self.cov.nbytes + self.mean.nbytes)
