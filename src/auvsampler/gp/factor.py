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

On a volume (several depth layers, ``V`` six times wider) the model also keeps ``L^-1`` and the
Gram matrix ``G = V V^T`` (``m x m`` each). An update after ``q`` was read then makes no pass
over ``V``: since ``V = L^-1 K_O,:``, a product ``c V`` is ``(c L^-1) K_O,:``, the convolution of
the observed cells' coefficients ``c L^-1`` (``O(k m^2)`` and ``k`` convolutions instead of
``O(k m n)``). With ``J`` the new cells, ``K_J V^T = (L^-1 (K^2)_OJ)^T`` (one plane convolution
per group of layers of equal land, and an ``m x m`` product), so ``A V^T = L_J^-1 (K_J V^T -
V_J^T G)``; ``S_J = K_J - V_J^T V`` and ``A S_old = A K - (A V^T) V`` are then one convolution
of ``k`` rows each. The new rows of ``L^-1`` are ``[-L_J^-1 V_J^T L^-1, L_J^-1]``. When ``q``
is first read after many rows (a rebuild after a refit), it is made from the prior's at once
with ``G`` (:meth:`FactorBackend._bulk_q`: two triangular passes over ``V``, no convolution of
``V``'s rows). Copies do not carry ``L^-1`` and ``G`` (they update as on one layer).

With ``L^-1`` kept, covariance rows need no pass over ``V`` either: ``V_J^T V`` is
``(V_J^T L^-1) K_O,:``, ``m^2`` multiply-adds a row and a convolution, against ``m n`` by
``V``; a volume takes whichever is cheaper (fewer observations than cells: the coefficients).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from scipy.linalg import blas, solve_triangular

from auvsampler.gp.cells import KernelConvolution, OceanCells
from auvsampler.gp.dense import observation_cholesky, subtract_gram, whiten
from auvsampler.gp.kernels import Kernel

#: Largest size of one block of V rows: under 4 MiB, from which numpy backs an array with huge
#: pages (resident 2 MiB at a time), so a partly filled block holds only the rows written.
BLOCK_BYTES = 4 * 2**20 - 1

#: Fewest rows in a block (on large grids, where a block is larger than ``BLOCK_BYTES``): fewer,
#: larger products per observation.
MIN_BLOCK_ROWS = 128

#: One row's convolution with a volume's kernel costs about as many multiply-adds as its
#: product with this many rows of ``V`` (measured on a 6 x 50 x 50 volume).
CONVOLUTION_COST_ROWS = 1200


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


def _add_product(out: np.ndarray, y: np.ndarray, a: np.ndarray) -> None:
    """``out += y @ a`` in place for C-ordered ``out`` and ``a``, through their
    Fortran-ordered transposes (``out.T += a.T @ y.T``)."""
    res = blas.dgemm(1.0, a.T, np.asfortranarray(y.T), beta=1.0, c=out.T, overwrite_c=True)
    if not np.shares_memory(res, out):  # pragma: no cover - BLAS copied after all
        out[...] = res.T


class GrowingSquare:
    """An ``m x m`` matrix that grows by rows and columns (capacity grown by a quarter as
    needed: a matrix made at once and grown a little later keeps little unused room)."""

    def __init__(self) -> None:
        self._a = np.zeros((0, 0))
        self.m = 0

    def append(self, rows: np.ndarray, symmetric: bool) -> None:
        """Add ``k`` rows ``(k, m + k)``; ``symmetric``: their transpose as the new columns too
        (else the new columns above the diagonal stay 0, as in a lower-triangular matrix)."""
        k = rows.shape[0]
        need = self.m + k
        if need > self._a.shape[0]:
            cap = max(need, self._a.shape[0] + self._a.shape[0] // 4, 64)
            grown = np.zeros((cap, cap))
            grown[: self.m, : self.m] = self._a[: self.m, : self.m]
            self._a = grown
        self._a[self.m : need, :need] = rows
        if symmetric:
            self._a[: self.m, self.m : need] = rows[:, : self.m].T
        self.m = need

    @property
    def matrix(self) -> np.ndarray:
        return self._a[: self.m, : self.m]

    def nbytes(self) -> int:
        return int(self._a.nbytes)


def _inverse_lower(chol: np.ndarray) -> np.ndarray:
    """``L^-1`` of a small lower-triangular ``L``."""
    if chol.shape[0] == 1:
        return 1.0 / chol
    return solve_triangular(chol, np.eye(chol.shape[0]), lower=True, check_finite=False)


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
        volume = self.cells.n_layers > 1
        self._row_idx: list[int] = []  # state index of each row of V
        self._chol_inv = GrowingSquare() if volume else None  # L^-1, a volume's
        self._gram = GrowingSquare() if volume else None  # G = V V^T up to _q_rows, a volume's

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

    def v_columns(self, idx: np.ndarray, stop: int | None = None) -> np.ndarray:
        """``V[:stop, idx]`` as an ``(stop, k)`` array."""
        stop = self.m if stop is None else stop
        out = np.empty((stop, len(idx)))
        for block, lo, hi, row in self._spans(0, stop):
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

    def times_v(self, y: np.ndarray, stop: int, start: int = 0) -> np.ndarray:
        """``y @ V[start:stop]`` for ``y`` of shape ``(k, stop - start)`` -> ``(k, n)``, summed
        over the blocks from the first block's product (no zero-filled ``(k, n)`` array to add
        it to)."""
        out: np.ndarray | None = None
        for block, lo, hi, row in self._spans(start, stop):
            cols = slice(row - start, row - start + hi - lo)
            if y.shape[0] == 1:
                part = _vec_mat(y[0, cols], block[lo:hi])[None, :]
            elif out is not None and self.cells.n_layers > 1:
                # a volume's wide products: BLAS adds into ``out`` (no (k, n) temporary)
                _add_product(out, y[:, cols], block[lo:hi])
                continue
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
        return self._cov_rows(idx, self.v_columns(idx))

    def _cov_rows(self, idx: np.ndarray, v_j: np.ndarray, coef: np.ndarray | None = None
                  ) -> np.ndarray:
        """``S[idx, :]`` given ``V[:, idx]`` (and on a volume perhaps ``coef = V_J^T L^-1``):
        ``V_J^T V`` by a pass over ``V`` or, where cheaper, as the convolution
        ``coef K_O,:`` (see :meth:`_by_coefficients`)."""
        rows = self.cells.kernel_rows(self.kernel, idx)
        if not self.m:
            return rows
        if self._by_coefficients(have_coef=coef is not None):
            if coef is None:
                coef = self._coefficients(v_j)
            rows -= self._convolution().apply(self._on_observed(coef))
        else:
            rows -= self.times_v(np.ascontiguousarray(v_j.T), self.m)
        return rows

    def _coefficients(self, v_j: np.ndarray) -> np.ndarray:
        """``V_J^T L^-1`` (``(k, m)``): ``V_J^T V`` is these coefficients times ``K_O,:``."""
        assert self._chol_inv is not None
        return v_j.T @ self._chol_inv.matrix

    def _by_coefficients(self, have_coef: bool) -> bool:
        """Whether covariance rows are cheaper from the coefficients (``m^2`` multiply-adds
        a row unless given, and a convolution) than by a pass over ``V`` (``m n``); only on a
        volume, whose ``L^-1`` is kept."""
        if self._chol_inv is None or self._chol_inv.m != self.m:
            return False
        n, m = self.cells.n, self.m
        return (0 if have_coef else m * m) + CONVOLUTION_COST_ROWS * n < m * n

    def _convolution(self) -> KernelConvolution:
        if self._conv is None:
            self._conv = KernelConvolution(self.cells, self.kernel)
        return self._conv

    def update(self, idx: np.ndarray, y: np.ndarray, noise_var_c2: np.ndarray) -> np.ndarray:
        """Condition on ``y`` at state indices ``idx``; returns ``(2, k)``: whitened innovations
        and the log-diagonal of their Cholesky factor."""
        if self._chol_inv is None:
            s_j = self.cov_rows(idx)
            chol = observation_cholesky(s_j[:, idx], noise_var_c2)
            a, innov = whiten(chol, s_j, y - self.mean[idx])
        elif (self._gram is not None and self._q is not None
              and self._q_rows == self._gram.m == self.m):
            a, innov, chol = self._fused_update(idx, y, noise_var_c2)
        else:
            v_j = self.v_columns(idx)
            coef = self._coefficients(v_j)
            s_j = self._cov_rows(idx, v_j, coef)
            chol = observation_cholesky(s_j[:, idx], noise_var_c2)
            a, innov = whiten(chol, s_j, y - self.mean[idx])
            self._grow_chol_inv(coef, _inverse_lower(chol))
        self.mean += a.T @ innov
        self.var -= np.einsum("ij,ij->j", a, a)
        self._append(a)
        self._row_idx.extend(np.asarray(idx).tolist())
        return np.vstack([innov, np.log(np.diag(chol))])

    def _fused_update(self, idx: np.ndarray, y: np.ndarray, noise_var_c2: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A volume's update with ``q``, ``L^-1`` and ``G`` current, by convolutions instead of
        passes over ``V`` (see the module docstring); all three stay current. Returns
        ``(A, z, L_J)``."""
        assert self._conv is not None and self._q is not None
        assert self._chol_inv is not None and self._gram is not None
        m = self.m
        k_j = self.cells.kernel_rows(self.kernel, idx)
        v_j = self.v_columns(idx)
        if m:
            kk = self._conv.kernel_square_rows(idx, self._row_idx)  # (K^2)_JO
            k_vt = kk @ self._chol_inv.matrix.T  # K_J V^T
            s_vt = k_vt - v_j.T @ self._gram.matrix  # S_J V^T
        else:
            s_vt = np.zeros((idx.size, 0))
        chol = observation_cholesky(k_j[:, idx] - v_j.T @ v_j, noise_var_c2)
        inv = _inverse_lower(chol)
        w = inv @ s_vt  # A V^T
        coef = self._coefficients(v_j)
        if m:  # V_J^T V = (V_J^T L^-1) K_O,: and (A V^T) V alike
            linv = self._chol_inv.matrix
            k_j -= self._conv.apply(self._on_observed(coef))
        a = inv @ k_j
        innov = inv @ (y - self.mean[idx])
        a_s = self._conv.apply(a - self._on_observed(w @ linv) if m else a)
        gram_aa = a @ a.T
        q = self._q - 2.0 * np.einsum("ij,ij->j", a, a_s)
        q += np.einsum("ij,ij->j", a, gram_aa @ a)
        self._q = q
        self._q_rows = m + idx.size
        self._grow_chol_inv(coef, inv)
        self._gram.append(np.hstack([w, gram_aa]), symmetric=True)
        return a, innov, chol

    def _on_observed(self, coef: np.ndarray) -> np.ndarray:
        """``(k, m)`` coefficients of the observations as ``(k, n)`` state vectors (summed
        where cells repeat): ``coef K_O,: = _on_observed(coef) K``."""
        out = np.zeros((coef.shape[0], self.cells.n))
        np.add.at(out.T, np.asarray(self._row_idx, dtype=np.intp), coef.T)
        return out

    def _grow_chol_inv(self, coef: np.ndarray, inv: np.ndarray) -> None:
        """Append the rows ``[-L_J^-1 V_J^T L^-1, L_J^-1]`` of ``L^-1`` (``coef``:
        ``V_J^T L^-1``)."""
        assert self._chol_inv is not None
        left = -(inv @ coef)
        self._chol_inv.append(np.hstack([left, inv]), symmetric=False)

    def _start_q(self) -> None:
        """The convolution, and ``q`` of the prior if none is held yet."""
        if self._q is None:
            self._q = self._convolution().squared_row_sums()
            self._q_rows = 0

    def sq_colsum(self) -> np.ndarray:
        """``sum_k S[k, i]^2`` for every cell, exact (pending rows folded in now)."""
        if (self._q is None and self.m and self._gram is not None and self._gram.m == 0
                and self._chol_inv is not None):
            self._start_q()
            self._q = self._bulk_q()
            self._q_rows = self.m
        self._start_q()
        if self._q_rows < self.m:
            q = self._q.copy()  # never mutate an array a copy may share
            gram = self._gram if self._gram is not None and self._gram.m == self._q_rows else None
            for block, lo, hi, row in self._spans(self._q_rows, self.m):
                a = block[lo:hi]
                a_s = self._conv.apply(a)
                a_vt = self.times_vt(a, row) if row else np.zeros((hi - lo, 0))
                if row:
                    a_s -= self.times_v(a_vt, row)
                gram_aa = a @ a.T
                q -= 2.0 * np.einsum("ij,ij->j", a, a_s)
                q += np.einsum("ij,ij->j", a, gram_aa @ a)
                if gram is not None:
                    gram.append(np.hstack([a_vt, gram_aa]), symmetric=True)
            self._q = q
            self._q_rows = self.m
        return self._q

    def _bulk_q(self) -> np.ndarray:
        """A volume's ``q`` from the prior's with every row of ``V`` at once, and ``G``.

        With ``H = (K K)_O,:`` (one plane convolution per row and group of layers of equal
        land), ``V K = L^-1 H`` and ``M = H_:,O``: ``G = L^-1 M L^-T`` and
        ``q = diag(K^2) - 2 colsum(H * L^-T V) + 2 colsum(V * G~ V)``, ``G~`` the lower
        triangle of ``G`` with its diagonal halved (``colsum(V * G V)`` by symmetry). Each of
        the two passes over ``V`` is a product with a triangular factor (``m^2 n / 2``
        multiply-adds each)."""
        assert self._conv is not None and self._chol_inv is not None and self._gram is not None
        m = self.m
        inv = self._chol_inv.matrix
        obs = np.asarray(self._row_idx, dtype=np.intp)
        every = np.arange(self.cells.n)
        q = self._conv.squared_row_sums()
        gram = np.empty((m, m))
        for _, lo, hi, row in self._spans(0, m):
            stop = row + hi - lo
            h = self._conv.kernel_square_rows(obs[row:stop], every)
            gram[row:stop] = h[:, obs]
            b = self.times_v(np.ascontiguousarray(inv[row:, row:stop].T), m, start=row)
            q -= 2.0 * np.einsum("ij,ij->j", h, b)
        gram = inv @ gram @ inv.T
        gram = 0.5 * (gram + gram.T)
        lower = np.tril(gram)
        lower[np.diag_indices(m)] *= 0.5
        for block, lo, hi, row in self._spans(0, m):
            stop = row + hi - lo
            gv = self.times_v(np.ascontiguousarray(lower[row:stop, :stop]), stop)
            q += 2.0 * np.einsum("ij,ij->j", block[lo:hi], gv)
        self._gram.append(gram, symmetric=False)
        return q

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
        new._row_idx = list(self._row_idx)
        new._chol_inv = new._gram = None  # a copy updates without them
        return new

    def nbytes(self) -> int:
        squares = sum(f.nbytes() for f in (self._chol_inv, self._gram) if f is not None)
        return int(sum(b.nbytes for b in self._blocks) + 3 * self.mean.nbytes + squares)
