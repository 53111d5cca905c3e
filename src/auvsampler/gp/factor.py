"""Observation-space backend: exact posterior without any ``n x n`` matrix.

With ``m`` observations at cells ``O`` and ``L`` the lower Cholesky factor of ``K_OO + R``, the
model keeps ``V = L^-1 K_O,:`` (``m x n``) and whitened innovations ``z = L^-1 (y - mu0_O)``:

* posterior covariance ``S = K - V^T V``; variance ``diag(K) - colsum(V^2)``;
* posterior mean ``mu0 + V^T z``.

A new block of observations at cells ``J`` appends rows ``A = L_J^-1 S_J,:`` to ``V`` (``L_J`` the
Cholesky factor of ``S_JJ + R_J``, the Schur complement), so the mean and variance update in
``O(m n)`` and nothing already stored changes. Memory ``8 m n`` bytes.

``variance_reduction_grid`` needs ``q_i = sum_k S_ki^2`` (``diag(S^2)``). It is kept exactly,
lazily: rows of ``V`` added since the last request are folded in with
``q -= 2 colsum(A * (A S_old)) - colsum(A * (A A^T) A)``, where
``A S_old = A K - (A V_old^T) V_old`` and ``A K`` is a masked FFT convolution (the kernel is
stationary on a regular grid). The prior ``diag(K^2)`` is one convolution too. So this backend
has no approximation; its round-off in ``q`` is ~1e-11 C^4 absolute (the terms cancel from
``diag(K^2) ~ 1`` down to the posterior's value), against ~1e-17 for the dense backend.

Rows of ``V`` are stored in fixed-size blocks that are never written once full; ``copy()``
shares them and duplicates only the partly filled last block, so copies for look-ahead are
cheap (``O(n)`` plus one block).

A volume of depth layers has its own backend (:mod:`auvsampler.gp.volume_backend`), which holds
no rows of ``V``.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from auvsampler.gp.cells import KernelConvolution, OceanCells
from auvsampler.gp.dense import observation_cholesky, subtract_gram, whiten
from auvsampler.gp.kernels import Kernel

#: Largest size of one block of V rows: under 4 MiB, from which numpy backs an array with huge
#: pages (resident 2 MiB at a time), so a partly filled block holds only the rows written.
BLOCK_BYTES = 4 * 2**20 - 1

#: Fewest rows in a block (on large grids, where a block is larger than ``BLOCK_BYTES``): fewer,
#: larger products per observation.
MIN_BLOCK_ROWS = 128


def _vec_mat(y: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``y @ a`` by numpy's own loop, not BLAS.

    A matrix-vector product is memory-bound, so BLAS threads gain little; on a busy machine
    they lose a lot (a multithreaded OpenBLAS gemv was measured 5-15x slower than this loop
    while other processes held the cores).
    """
    return np.einsum("i,ij->j", y, a)


def _mat_vec(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``a @ x`` by numpy's own loop (see :func:`_vec_mat`)."""
    return np.einsum("ij,j->i", a, x)


class FactorBackend:
    """Posterior over ``n`` sea cells from the observation-space Cholesky factor."""

    name = "factor"

    def __init__(self, cells: OceanCells, kernel: Kernel, prior_mean: np.ndarray) -> None:
        self.cells = cells
        self.kernel = kernel
        self.prior_mean = prior_mean
        self.block_rows = int(max(MIN_BLOCK_ROWS, min(512, BLOCK_BYTES // (8 * cells.n))))
        self.prior_var = cells.prior_variance(kernel)
        self._conv: KernelConvolution | None = None
        self.reset()

    def reset(self) -> None:
        """Back to the prior."""
        self.mean = self.prior_mean.copy()
        self.var = self.prior_var.copy()
        self._blocks: list[np.ndarray] = []
        self.m = 0
        self._q: np.ndarray | None = None
        self._q_rows = 0  # rows of V folded into _q

    # -- V storage ---------------------------------------------------------------------------
    def _spans(self, start: int, stop: int) -> Iterator[tuple[np.ndarray, int, int, int]]:
        """``(block, row_in_block_start, row_in_block_stop, global_start)`` covering rows."""
        b = self.block_rows
        row = start
        while row < stop:
            k = row // b
            lo = row - k * b
            hi = min(stop - k * b, b)
            yield self._blocks[k], lo, hi, row
            row = k * b + hi

    def _append(self, rows: np.ndarray) -> None:
        done = 0
        while done < rows.shape[0]:
            if self.m % self.block_rows == 0:
                self._blocks.append(np.empty((self.block_rows, self.cells.n)))
            block = self._blocks[-1]
            lo = self.m % self.block_rows
            take = min(self.block_rows - lo, rows.shape[0] - done)
            block[lo : lo + take] = rows[done : done + take]
            done += take
            self.m += take

    def v_columns(self, idx: np.ndarray) -> np.ndarray:
        """``V[:, idx]`` as an ``(m, k)`` array."""
        out = np.empty((self.m, len(idx)))
        for block, lo, hi, row in self._spans(0, self.m):
            out[row : row + hi - lo] = block[lo:hi][:, idx]
        return out

    def times_vt(self, x: np.ndarray, stop: int) -> np.ndarray:
        """``x @ V[:stop].T`` for ``x`` of shape ``(k, n)`` -> ``(k, stop)``."""
        out = np.empty((x.shape[0], stop))
        for block, lo, hi, row in self._spans(0, stop):
            if x.shape[0] == 1:
                out[0, row : row + hi - lo] = _mat_vec(block[lo:hi], x[0])
            else:
                out[:, row : row + hi - lo] = x @ block[lo:hi].T
        return out

    def times_v(self, y: np.ndarray, stop: int) -> np.ndarray:
        """``y @ V[:stop]`` for ``y`` of shape ``(k, stop)`` -> ``(k, n)``, summed over the
        blocks from the first block's product (no zero-filled ``(k, n)`` array to add it to)."""
        out: np.ndarray | None = None
        for block, lo, hi, row in self._spans(0, stop):
            cols = slice(row, row + hi - lo)
            if y.shape[0] == 1:
                part = _vec_mat(y[0, cols], block[lo:hi])[None, :]
            else:
                part = y[:, cols] @ block[lo:hi]
            if out is None:
                out = part
            else:
                out += part
        return np.zeros((y.shape[0], self.cells.n)) if out is None else out

    # -- posterior -----------------------------------------------------------------------------
    def cov_rows(self, idx: np.ndarray) -> np.ndarray:
        """Posterior covariance rows ``S[idx, :] = K[idx, :] - V[:, idx]^T V``."""
        idx = np.asarray(idx, dtype=np.intp)
        rows = self.cells.kernel_rows(self.kernel, idx)
        if self.m:
            rows -= self.times_v(np.ascontiguousarray(self.v_columns(idx).T), self.m)
        return rows

    def update(self, idx: np.ndarray, y: np.ndarray, noise_var_c2: np.ndarray) -> np.ndarray:
        """Condition on ``y`` at state indices ``idx``; returns ``(2, k)``: whitened innovations
        and the log-diagonal of their Cholesky factor."""
        s_j = self.cov_rows(idx)
        chol = observation_cholesky(s_j[:, idx], noise_var_c2)
        a, innov = whiten(chol, s_j, y - self.mean[idx])
        self.mean += a.T @ innov
        self.var -= np.einsum("ij,ij->j", a, a)
        self._append(a)
        return np.vstack([innov, np.log(np.diag(chol))])

    def sq_colsum(self) -> np.ndarray:
        """``sum_k S[k, i]^2`` for every cell, exact (pending rows folded in now)."""
        if self._conv is None:
            self._conv = KernelConvolution(self.cells, self.kernel)
        if self._q is None:
            self._q = self._conv.squared_row_sums()
            self._q_rows = 0
        if self._q_rows < self.m:
            q = self._q.copy()  # never mutate an array a copy may share
            for block, lo, hi, row in self._spans(self._q_rows, self.m):
                a = block[lo:hi]
                a_s = self._conv.apply(a)
                if row:
                    a_s -= self.times_v(self.times_vt(a, row), row)
                q -= 2.0 * np.einsum("ij,ij->j", a, a_s)
                q += np.einsum("ij,ij->j", a, (a @ a.T) @ a)
            self._q = q
            self._q_rows = self.m
        return self._q

    def covariance(self) -> np.ndarray:
        """The full posterior covariance, ``n x n`` (checks, and the switch to dense)."""
        k = self.cells.kernel_matrix(self.kernel)
        for block, lo, hi, _ in self._spans(0, self.m):
            subtract_gram(k, block[lo:hi])
        return k

    def copy(self) -> FactorBackend:
        new = object.__new__(FactorBackend)
        new.__dict__.update(self.__dict__)
        new.mean = self.mean.copy()
        new.var = self.var.copy()
        new._blocks = list(self._blocks)
        if self.m % self.block_rows:  # the partly filled block is private to each copy
            new._blocks[-1] = self._blocks[-1].copy()
        return new

    def nbytes(self) -> int:
        return int(sum(b.nbytes for b in self._blocks) + 3 * self.mean.nbytes)
