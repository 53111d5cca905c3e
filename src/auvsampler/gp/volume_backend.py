"""Observation-space backend from ``L^-1``: the exact posterior in ``4 m^2`` bytes.

On a volume of depth layers the state has ``n`` = layers x columns entries, and the factor
rows of :class:`~auvsampler.gp.factor.FactorBackend` (``m x n``) would hold 8 bytes per
observation and state entry. The same holds for a map of one large layer that no planner asks
for covariance rows (the simulator's combined map of a 20 km square: 3 000 cells held on
40 000 sea cells are 1 GB of factor rows, 40 MB of ``L^-1``). This backend keeps ``L^-1``
only (``m x m``; ``L`` the Cholesky factor of ``K_OO + R``, so ``C = (K_OO + R)^-1 =
L^-T L^-1``) and reaches every product with the posterior through the prior covariance
``K``, which is a masked FFT convolution (:class:`~auvsampler.gp.cells.KernelConvolution`):

* covariance rows ``S_J,: = K_J,: - c K_O,:`` with ``c = K_JO C = (L^-1 K_OJ)^T L^-1``
  (``2 m^2`` multiply-adds a row, then one convolution of ``c`` scattered onto the observed
  cells);
* a new block ``J`` of observations: ``A = L_J^-1 S_J,:`` (``L_J`` the Cholesky factor of
  ``S_JJ + R_J``) updates the mean (``+ A^T z``) and variance (``- colsum(A^2)``), and
  ``L^-1`` gains the rows ``[-L_J^-1 c, L_J^-1]`` (nothing held changes, which keeps the
  round-off of many small updates at that of one);
* ``q_i = sum_k S_ki^2`` (the variance reductions) is made from covariance rows when first
  read, then kept at every update with ``q -= 2 colsum(A * (A S)) - colsum(A * (A A^T) A)``,
  ``A S = A K - ((A K)_:,O C) K_O,:`` (two convolutions of the block's rows).

While they take at most ``ROW_BUDGET_BYTES`` (or the budget given) the rows
``V = L^-1 K_O,:`` are kept as well: with few observations the product ``V_J^T V`` is cheaper
than a convolution. Beyond, memory is ``4 m^2`` bytes (``L^-1``'s lower triangle, in the
bands of rows it grew by) plus a few state vectors.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular

from auvsampler.gp.cells import KernelConvolution, OceanCells
from auvsampler.gp.dense import observation_cholesky, whiten
from auvsampler.gp.kernels import Kernel

#: Rows of the state read at once when ``q`` or the covariance is made from covariance rows.
ROWS_PER_PASS = 256

#: Rows of ``L^-1`` per band once small bands are merged (see :class:`LowerBands`).
BAND_ROWS = 512

#: The factor rows ``V = L^-1 K_O,:`` are also kept while they take at most this many bytes:
#: with few observations a product with them is cheaper than a convolution.
ROW_BUDGET_BYTES = 128 * 2**20

#: On one layer the kept rows of ``V`` are packed into blocks of this many rows (fewer, larger
#: products than one block per update); a volume's stay one block per update.
PACKED_ROWS = 256

#: Rows of ``coef K_O,:`` made at once (rounded to whole chunks of the convolution).
EXPLAINED_ROWS = 32

#: One row's convolution costs about as many multiply-adds as its product with this many rows
#: of ``V`` (measured on a 6 x 50 x 50 volume).
CONVOLUTION_COST_ROWS = 1200


class LowerBands:
    """A lower-triangular ``m x m`` matrix held as bands of rows: band ``b`` holds rows
    ``[start_b, stop_b)`` up to column ``stop_b``, so nothing above a band's diagonal block is
    stored and growing copies at most the latest ``BAND_ROWS`` rows. Bands never change once
    added (a copy shares them)."""

    def __init__(self, bands: list[np.ndarray] | None = None) -> None:
        self._bands = [] if bands is None else bands
        self.m = sum(b.shape[0] for b in self._bands)

    def append(self, rows: np.ndarray) -> None:
        """Add ``k`` rows ``(k, m + k)``; the small bands since the last merge are merged into
        one once they hold ``BAND_ROWS`` rows (fewer, larger products)."""
        self._bands.append(np.ascontiguousarray(rows))
        self.m += rows.shape[0]
        small = 0
        while small < len(self._bands) and self._bands[-1 - small].shape[0] < BAND_ROWS:
            small += 1
        tail = self._bands[len(self._bands) - small :]
        if small > 1 and sum(b.shape[0] for b in tail) >= BAND_ROWS:
            merged = np.zeros((sum(b.shape[0] for b in tail), self.m))
            row = 0
            for band in tail:
                merged[row : row + band.shape[0], : band.shape[1]] = band
                row += band.shape[0]
            self._bands[len(self._bands) - small :] = [merged]

    def times(self, x: np.ndarray) -> np.ndarray:
        """``L @ x`` for ``x`` of shape ``(m, k)``."""
        out = np.empty((self.m, x.shape[1]))
        start = 0
        for band in self._bands:
            stop = band.shape[1]
            out[start:stop] = band @ x[:stop]
            start = stop
        return out

    def left_times(self, y: np.ndarray) -> np.ndarray:
        """``y @ L`` for ``y`` of shape ``(k, m)``."""
        out = np.zeros((y.shape[0], self.m))
        start = 0
        for band in self._bands:
            stop = band.shape[1]
            out[:, :stop] += y[:, start:stop] @ band
            start = stop
        return out

    def copy(self) -> LowerBands:
        return LowerBands(list(self._bands))

    def nbytes(self) -> int:
        return int(sum(b.nbytes for b in self._bands))


class VolumeBackend:
    """Posterior over ``n`` sea cells (a volume's or one layer's) from ``L^-1`` (see the module
    docstring)."""

    name = "factor"

    def __init__(self, cells: OceanCells, kernel: Kernel, prior_mean: np.ndarray,
                 row_budget_bytes: int = ROW_BUDGET_BYTES) -> None:
        self.cells = cells
        self.kernel = kernel
        self.prior_mean = prior_mean
        self.prior_var = cells.prior_variance(kernel)
        self.row_budget_bytes = int(row_budget_bytes)
        """The rows of ``V`` are kept while they take at most this many bytes."""
        # a layer's convolutions may differ from the factor backend's at round-off (no result
        # of one is compared bit for bit with the other's); a volume's stay as they were
        self._conv = KernelConvolution(cells, kernel, pruned=cells.n_layers == 1)
        self.reset()

    def reset(self) -> None:
        """Back to the prior."""
        self.mean = self.prior_mean.copy()
        self.var = self.prior_var.copy()
        self._obs: list[int] = []  # state index of each observation
        self._inverse = LowerBands()  # L^-1, L the Cholesky factor of K_OO + R
        self._q: np.ndarray | None = None
        self._rows: list[np.ndarray] | None = []  # V in blocks, while within the budget
        #: one layer: ``_rows`` are views of the first rows of ``PACKED_ROWS``-row buffers
        self._packed = self.cells.n_layers == 1

    @property
    def m(self) -> int:
        """Observations held."""
        return self._inverse.m

    # -- products ----------------------------------------------------------------------------
    def _on_observed(self, coef: np.ndarray) -> np.ndarray:
        """``(k, m)`` coefficients of the observations as ``(k, n)`` state vectors (summed
        where cells repeat): ``coef K_O,: = _on_observed(coef) K``."""
        k, n = coef.shape[0], self.cells.n
        # a bin count adds each row's coefficients into their cells in observation order, as
        # ``np.add.at`` does (the same sums, bit for bit), a few times faster
        at = (np.arange(k, dtype=np.intp)[:, None] * n
              + np.asarray(self._obs, dtype=np.intp)[None, :])
        return np.bincount(at.ravel(), weights=coef.ravel(), minlength=k * n).reshape(k, n)

    def _minus_explained(self, rows: np.ndarray, coef: np.ndarray) -> np.ndarray:
        """``rows - coef K_O,:`` in place, about ``EXPLAINED_ROWS`` rows at a time (whole chunks
        of the convolution, so the same chunks and values as all at once): the coefficients
        on the state and their convolution are ``(k, n)`` temporaries."""
        chunk = self._conv.chunk_rows
        step = max(1, EXPLAINED_ROWS // chunk) * chunk
        for lo in range(0, rows.shape[0], step):
            rows[lo : lo + step] -= self._conv.apply(self._on_observed(coef[lo : lo + step]))
        return rows

    def _v_columns(self, idx: np.ndarray, k_jo: np.ndarray) -> np.ndarray:
        """``V_J = L^-1 K_OJ`` (``(m, k)``), from the held rows or the triangular product."""
        if self._rows is not None:
            return np.vstack([block[:, idx] for block in self._rows])
        return self._inverse.times(np.ascontiguousarray(k_jo.T))

    def _by_rows(self) -> bool:
        """Whether covariance rows are cheaper by the held rows of ``V`` (``m n`` multiply-adds a
        row) than by the coefficients (``m^2`` and a convolution)."""
        n, m = self.cells.n, self.m
        return self._rows is not None and m * n <= m * m + CONVOLUTION_COST_ROWS * n

    def _rows_and_coefficients(self, idx: np.ndarray, want_coef: bool = False
                               ) -> tuple[np.ndarray, np.ndarray | None]:
        """``S[idx, :]`` and (when computed or wanted) ``c = K_JO C = V_J^T L^-1``."""
        rows = self.cells.kernel_rows(self.kernel, idx)
        if not self.m:
            return rows, np.zeros((idx.size, 0))
        v_j = self._v_columns(idx, rows[:, self._obs])
        coef = None
        if self._by_rows():
            assert self._rows is not None
            start = 0
            for block in self._rows:
                rows -= v_j[start : start + block.shape[0]].T @ block
                start += block.shape[0]
        else:
            coef = self._inverse.left_times(v_j.T)
            self._minus_explained(rows, coef)
        if want_coef and coef is None:
            coef = self._inverse.left_times(v_j.T)
        return rows, coef

    def cov_rows(self, idx: np.ndarray) -> np.ndarray:
        """Posterior covariance rows ``S[idx, :]``."""
        return self._rows_and_coefficients(np.asarray(idx, dtype=np.intp))[0]

    # -- updates -----------------------------------------------------------------------------
    def update(self, idx: np.ndarray, y: np.ndarray, noise_var_c2: np.ndarray) -> np.ndarray:
        """Condition on ``y`` at state indices ``idx``; returns ``(2, k)``: whitened innovations
        and the log-diagonal of their Cholesky factor. Nothing changes when their covariance
        is not positive definite (ValueError)."""
        idx = np.asarray(idx, dtype=np.intp)
        s_j, coef = self._rows_and_coefficients(idx, want_coef=True)
        assert coef is not None
        chol = observation_cholesky(s_j[:, idx], noise_var_c2)
        a, innov = whiten(chol, s_j, y - self.mean[idx])
        if self._q is not None:
            self._q = self._fold_q(a)
        self.mean += a.T @ innov
        self.var -= np.einsum("ij,ij->j", a, a)
        inv = _inverse_lower(chol)
        self._inverse.append(np.hstack([-(inv @ coef), inv]))
        self._obs.extend(idx.tolist())
        if self._rows is not None:
            if self._packed:
                self._pack(a)
            else:
                self._rows.append(a)
            if 8 * self.m * self.cells.n > self.row_budget_bytes:
                self._rows = None  # from here on the products go by L^-1 alone
        return np.vstack([innov, np.log(np.diag(chol))])

    def _pack(self, a: np.ndarray) -> None:
        """Append the rows ``a`` of ``V`` to the packed blocks (a new buffer when the last is
        full; the views held never change, so copies may share them)."""
        assert self._rows is not None
        done = 0
        while done < a.shape[0]:
            if not self._rows or self._rows[-1].shape[0] == PACKED_ROWS:
                self._rows.append(np.empty((PACKED_ROWS, self.cells.n))[:0])
            last = self._rows[-1]
            buffer = last.base
            assert buffer is not None
            lo = last.shape[0]
            take = min(PACKED_ROWS - lo, a.shape[0] - done)
            buffer[lo : lo + take] = a[done : done + take]
            self._rows[-1] = buffer[: lo + take]
            done += take

    def _fold_q(self, a: np.ndarray) -> np.ndarray:
        """``q`` after the rows ``a`` of a new block (computed before ``L^-1`` grows)."""
        assert self._q is not None
        a_k = self._conv.apply(a)
        if self.m:
            v = self._inverse.times(np.ascontiguousarray(a_k[:, self._obs].T))
            a_s = self._minus_explained(a_k, self._inverse.left_times(v.T))
        else:
            a_s = a_k
        q = self._q - 2.0 * np.einsum("ij,ij->j", a, a_s)
        return q + np.einsum("ij,ij->j", a, (a @ a.T) @ a)

    # -- reads -------------------------------------------------------------------------------
    def sq_colsum(self) -> np.ndarray:
        """``sum_k S[k, i]^2`` for every cell, exact; kept current from its first read."""
        if self._q is None:
            if not self.m:
                self._q = self._conv.squared_row_sums()
            else:
                q = np.zeros(self.cells.n)
                for lo in range(0, self.cells.n, ROWS_PER_PASS):
                    rows = self.cov_rows(np.arange(lo, min(lo + ROWS_PER_PASS, self.cells.n)))
                    q += np.einsum("ij,ij->j", rows, rows)
                self._q = q
        return self._q

    def covariance(self) -> np.ndarray:
        """The full posterior covariance, ``n x n`` (checks, and the switch to dense)."""
        n = self.cells.n
        out = np.empty((n, n))
        for lo in range(0, n, ROWS_PER_PASS):
            hi = min(lo + ROWS_PER_PASS, n)
            out[lo:hi] = self.cov_rows(np.arange(lo, hi))
        return 0.5 * (out + out.T)

    def copy(self) -> VolumeBackend:
        new = object.__new__(VolumeBackend)
        new.__dict__.update(self.__dict__)
        new.mean = self.mean.copy()
        new.var = self.var.copy()
        new._obs = list(self._obs)
        new._inverse = self._inverse.copy()
        new._rows = None if self._rows is None else list(self._rows)  # blocks never change
        if new._rows and self._packed and new._rows[-1].shape[0] < PACKED_ROWS:
            # the partly filled buffer is private to each copy (both write their next rows)
            part = new._rows[-1]
            buffer = np.empty((PACKED_ROWS, self.cells.n))
            buffer[: part.shape[0]] = part
            new._rows[-1] = buffer[: part.shape[0]]
        return new  # ``_q`` is replaced, never changed in place: shared safely

    def nbytes(self) -> int:
        vectors = (self.mean, self.var) if self._q is None else (self.mean, self.var, self._q)
        rows = 0 if self._rows is None else sum(b.nbytes for b in self._rows)
        return int(self._inverse.nbytes() + rows + sum(v.nbytes for v in vectors))


def _inverse_lower(chol: np.ndarray) -> np.ndarray:
    """``L^-1`` of a small lower-triangular ``L``."""
    return solve_triangular(chol, np.eye(chol.shape[0]), lower=True, check_finite=False)
