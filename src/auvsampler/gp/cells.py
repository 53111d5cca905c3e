"""The sea cells of a mission grid as the GP's index set, and kernel products on them.

The model's state vectors have one entry per sea cell, in ascending flat-index order of the
volume ``(layer, ix, iy)`` (``grid.layer_ocean``; on a one-layer grid the order of
``grid.ocean_flat_indices``). Distances between cells are ``cell_size_m * hypot(d_ix, d_iy)``
computed from integer index offsets, so every backend sees bit-identical kernel values. On a
grid of several layers the covariance is separable: the horizontal kernel times the layers'
correlation matrix (:mod:`auvsampler.gp.vertical`).

An optional per-cell amplitude ``a`` makes the prior covariance non-stationary:
``K_ij = a_i a_j k(d_ij)`` (the kernel's variance scaled up where ``a > 1``, down where ``a < 1``),
positive definite whenever ``k`` is.
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.fft

from auvsampler.gp.kernels import KERNELS, Kernel
from auvsampler.grid import Cell, MissionGrid

#: Kernels that are a function of the distance alone, elementwise (looked up per cell offset).
_DISTANCE_KERNELS = frozenset(KERNELS.values())

#: Rows of the prior covariance computed at once: each of the kernel's few temporaries is
#: ``8 * KERNEL_CHUNK_ROWS * n`` bytes (0.6 MB at 2 500 cells).
KERNEL_CHUNK_ROWS = 32


class OceanCells:
    """Map between grid cells / flat indices and the GP's state index (sea cells only).

    ``vertical`` is the layers' ``(n_layers, n_layers)`` correlation matrix: given on a grid of
    several layers, the cells are the volume's; None (or a one-layer grid), they are the first
    layer's. ``shape`` is the shape of every per-cell output: ``grid.shape`` for one layer,
    ``grid.volume_shape`` for the volume.
    """

    def __init__(self, grid: MissionGrid, amplitude: np.ndarray | None = None,
                 vertical: np.ndarray | None = None) -> None:
        self.grid = grid
        self.n_layers = grid.n_layers if vertical is not None else 1
        self.shape = grid.shape if self.n_layers == 1 else grid.volume_shape
        self.flat = (grid.ocean_flat_indices if self.n_layers == 1
                     else np.flatnonzero(grid.layer_ocean.ravel()))
        self.n = int(self.flat.size)
        self.layer, self.plane = np.divmod(self.flat, grid.n_cells)
        self.ix, self.iy = np.divmod(self.plane, grid.ny)
        edges = np.searchsorted(self.layer, np.arange(self.n_layers + 1))
        #: ``(start, stop)`` of each layer's state indices (the state is ordered by layer)
        self.layer_spans = list(zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True))
        self.state_of_flat = np.full(self.n_layers * grid.n_cells, -1, dtype=np.intp)
        self.state_of_flat[self.flat] = np.arange(self.n)
        self.vertical = None if self.n_layers == 1 else self._check_vertical(vertical)
        self.amplitude = None if amplitude is None else self._check_amplitude(amplitude)
        self._table_key: tuple[object, ...] | None = None
        self._table = np.empty((0, 0))
        #: each sea cell's place in the offset table, from the table's centre (offset zero)
        self._sea_in_table = self.ix * (2 * grid.ny - 1) + self.iy

    def _check_vertical(self, vertical: np.ndarray | None) -> np.ndarray:
        shape = (self.n_layers, self.n_layers)
        got = () if vertical is None else np.shape(vertical)
        if got != shape:
            raise ValueError(f"a grid of {self.n_layers} depth layers needs their {shape} "
                             f"correlation matrix, got {got}")
        return np.asarray(vertical, dtype=float)

    def _check_amplitude(self, amplitude: np.ndarray) -> np.ndarray:
        """The per-cell amplitude as a state vector (from an ``(nx, ny)`` grid array, the same
        for every layer)."""
        arr = np.asarray(amplitude, dtype=float)
        if arr.shape != self.grid.shape:
            raise ValueError(
                f"amplitude has shape {arr.shape}, the grid needs {self.grid.shape} (nx, ny)"
            )
        sea = arr[self.ix, self.iy]
        if not (np.isfinite(sea).all() and (sea > 0).all()):
            raise ValueError("amplitude must be finite and > 0 on every sea cell")
        return sea.copy()

    def prior_variance(self, kernel: Kernel) -> np.ndarray:
        """Prior variance of every sea cell, C^2 (the diagonal of ``K``)."""
        var = np.full(self.n, float(kernel(np.zeros(1))[0]))
        if self.amplitude is not None:
            var *= self.amplitude**2
        return var

    def state_index(self, cell: Cell, layer: int = 0) -> int:
        """State index of a sea cell of a layer; ValueError naming the cell when off the grid,
        on land or of a layer the grid lacks."""
        ix, iy = _as_cell(cell)
        g = self.grid
        if not (0 <= ix < g.nx and 0 <= iy < g.ny):
            raise ValueError(f"cell ({ix}, {iy}) is outside the {g.nx} x {g.ny} grid")
        if self.n_layers == 1:
            if layer != 0:
                raise ValueError(f"this map has one depth layer; layer {layer!r} is not one "
                                 f"(layer 0 is at {g.depths_m[0]:g} m)")
            k = int(self.state_of_flat[ix * g.ny + iy])
            if k < 0:
                raise ValueError(f"cell ({ix}, {iy}) is land; land cells are not part of the "
                                 "model")
            return k
        if isinstance(layer, bool) or not isinstance(layer, numbers.Integral):
            raise ValueError(f"a depth layer is an integer, got {layer!r}")
        g.check_layers(int(layer))
        k = int(self.state_of_flat[int(layer) * g.n_cells + ix * g.ny + iy])
        if k < 0:
            raise ValueError(f"cell ({ix}, {iy}) is land at layer {layer} ({g.depths_m[layer]:g} "
                             "m); land cells are not part of the model")
        return k

    def state_indices(self, cells: object, layers: object = None) -> np.ndarray:
        """State indices of a sequence of sea cells (duplicates kept), of layer 0 or of the
        matching entries of ``layers``."""
        try:
            arr = np.asarray(cells)
        except (TypeError, ValueError):
            arr = np.empty(0)
        lay = np.zeros(len(arr), dtype=np.intp) if layers is None else np.asarray(layers)
        if (arr.ndim == 2 and arr.shape[1] == 2 and arr.dtype.kind in "iu"
                and lay.shape == (len(arr),) and lay.dtype.kind in "iu"):
            g = self.grid
            ix, iy = arr[:, 0], arr[:, 1]
            inside = ((ix >= 0) & (ix < g.nx) & (iy >= 0) & (iy < g.ny)
                      & (lay >= 0) & (lay < self.n_layers))
            if inside.all():
                k = self.state_of_flat[lay * g.n_cells + ix * g.ny + iy]
                if (k >= 0).all():
                    return k.astype(np.intp, copy=False)
        # slow path: names the offending cell
        cells_list = list(cells)  # type: ignore[call-overload]
        layer_list = [0] * len(cells_list) if layers is None else list(layers)  # type: ignore[call-overload]
        if len(layer_list) != len(cells_list):
            raise ValueError(f"{len(cells_list)} cells but {len(layer_list)} layers")
        return np.array([self.state_index(c, k) for c, k in zip(cells_list, layer_list,
                                                                  strict=True)], dtype=np.intp)

    def to_grid(self, values: np.ndarray) -> np.ndarray:
        """Scatter a state vector to an array of ``shape`` with NaN on land."""
        out = np.full(self.n_layers * self.grid.n_cells, np.nan)
        out[self.flat] = values
        return out.reshape(self.shape)

    def distances_m(self, rows: np.ndarray) -> np.ndarray:
        """``(len(rows), n)`` distances in metres from the cells ``rows`` to every sea cell."""
        rows = np.asarray(rows, dtype=np.intp)
        dx = self.ix[rows, None] - self.ix[None, :]
        dy = self.iy[rows, None] - self.iy[None, :]
        d = np.hypot(dx, dy)
        d *= self.grid.cell_size_m
        return d

    def _plane_kernel(self, kernel: Kernel, rows: np.ndarray) -> np.ndarray:
        """``(len(rows), nx * ny)`` horizontal kernel from the cells ``rows`` to every plane
        cell."""
        g = self.grid
        px, py = np.divmod(np.arange(g.n_cells), g.ny)
        d = np.hypot(self.ix[rows, None] - px[None, :], self.iy[rows, None] - py[None, :])
        d *= g.cell_size_m
        return kernel(d)

    def _offset_kernel(self, kernel: Kernel) -> np.ndarray:
        """The kernel at every offset ``(dx, dy)`` between cells, ``(2 nx - 1) x (2 ny - 1)``
        flat, offset zero at ``[nx - 1, ny - 1]`` (each distance computed as
        :meth:`distances_m` computes it, bit for bit)."""
        g = self.grid
        ax = np.abs(np.arange(1 - g.nx, g.nx))
        ay = np.abs(np.arange(1 - g.ny, g.ny))
        d = np.hypot(ax[:, None], ay[None, :])
        d *= g.cell_size_m
        return kernel(d).ravel()

    def _offset_table(self, kernel: Kernel) -> np.ndarray:
        """:meth:`_offset_kernel` as a ``(2 nx - 1, 2 ny - 1)`` table, kept for the kernel last
        asked about (a model asks with one kernel; the same values as made anew)."""
        key = (type(kernel), kernel.variance_c2, kernel.range_m)
        if self._table_key != key:
            g = self.grid
            self._table = self._offset_kernel(kernel).reshape(2 * g.nx - 1, 2 * g.ny - 1)
            self._table_key = key
        return self._table

    def _windows(self, table: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """``(len(rows), nx * ny)``: the kernel from each of the cells ``rows`` to every plane
        cell, the window of the offset table centred on the cell (a slice per row)."""
        g = self.grid
        out = np.empty((rows.size, g.nx, g.ny))
        x0 = (g.nx - 1 - self.ix[rows]).tolist()
        y0 = (g.ny - 1 - self.iy[rows]).tolist()
        for j, (x, y) in enumerate(zip(x0, y0, strict=True)):
            out[j] = table[x : x + g.nx, y : y + g.ny]
        return out.reshape(rows.size, -1)

    def kernel_rows(self, kernel: Kernel, rows: np.ndarray, chunk_rows: int = KERNEL_CHUNK_ROWS
                    ) -> np.ndarray:
        """Prior covariance rows ``K[rows, :]`` (amplitude applied), ``chunk_rows`` at a time:
        the distances and the kernel's temporaries never exceed a few chunks."""
        rows = np.asarray(rows, dtype=np.intp)
        out = np.empty((rows.size, self.n))
        # a shipped kernel is a function of the distance alone, and a cell pair's distance one of
        # its offset: the kernel is evaluated once per offset and looked up (the same values)
        table = self._offset_table(kernel) if type(kernel) in _DISTANCE_KERNELS else None
        g = self.grid
        for start in range(0, rows.size, chunk_rows):
            part = rows[start : start + chunk_rows]
            if self.vertical is None:
                if table is None:
                    k = kernel(self.distances_m(part))
                else:  # each offset's entry, from the table's centre shifted to the row's cell
                    shift = (g.nx - 1 - self.ix[part]) * (2 * g.ny - 1) + (g.ny - 1 - self.iy[part])
                    k = table.ravel()[np.add(self._sea_in_table[None, :], shift[:, None])]
            else:  # the horizontal kernel once per plane cell, then each layer's correlation
                if table is None:
                    plane_k = self._plane_kernel(kernel, part)
                else:
                    plane_k = self._windows(table, part)
                cv = self.vertical[self.layer[part]]
                k = np.empty((part.size, self.n))
                for layer, (lo, hi) in enumerate(self.layer_spans):
                    np.multiply(plane_k[:, self.plane[lo:hi]], cv[:, layer, None], out=k[:, lo:hi])
            if self.amplitude is not None:
                a = self.amplitude
                k *= a[part][:, None]
                k *= a[None, :]
            out[start : start + part.size] = k
        return out

    def kernel_matrix(self, kernel: Kernel) -> np.ndarray:
        """The full ``(n, n)`` prior covariance (no other n x n temporary)."""
        return self.kernel_rows(kernel, np.arange(self.n))


def _as_cell(cell: object) -> tuple[int, int]:
    """``(ix, iy)`` as Python ints; ValueError unless ``cell`` is a pair of integers."""
    try:
        pair: tuple[object, object] = cell  # type: ignore[assignment]
        ix, iy = pair
    except (TypeError, ValueError):
        raise ValueError(f"a cell is a pair (ix, iy) of integers, got {cell!r}") from None
    ints = []
    for v in (ix, iy):
        if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Integral):
            raise ValueError(f"a cell is a pair (ix, iy) of integers, got {cell!r}")
        ints.append(int(v))
    return ints[0], ints[1]


class KernelConvolution:
    """Products ``K v`` of the prior covariance with many state vectors, by FFT.

    The kernel is stationary and the cells are a regular lattice, so ``K`` restricted to the sea
    cells is a masked 2-D convolution: scatter ``v`` to the grid (zero on land), convolve with
    the kernel's table of offsets on a zero-padded grid, gather the sea cells back. Cost
    ``O(n log n)`` per vector instead of ``O(n^2)``; round-off ~1e-16 relative to ``sum |v| K``.
    With a per-cell amplitude ``a``, ``K = diag(a) C diag(a)`` with ``C`` stationary, so the
    vectors are scaled by ``a`` before and after the convolution. On several layers each layer
    is convolved alone (zero on its own land) and the results are mixed by the layers'
    correlation matrix before each layer's sea cells are gathered; the layers of a few rows are
    transformed at once, in y only: in x the convolution is a product with one ``nx x nx``
    Toeplitz matrix per frequency in y (the padding in x is never formed). The transforms use
    scipy's default number of threads (one; ``scipy.fft.set_workers`` for more, with the same
    result): on a busy machine threads only contend.
    """

    def __init__(self, cells: OceanCells, kernel: Kernel, chunk_rows: int = 32,
                 pruned: bool = False) -> None:
        g = cells.grid
        self.cells = cells
        self.kernel = kernel
        self.chunk_rows = max(1, chunk_rows // cells.n_layers)
        #: one layer: transform only the rows of the padded grid that hold data (forwards) or
        #: results (back), a third fewer operations than the full 2-D transform, with round-off
        #: of its own (so off where results must stay as they were)
        self.pruned = bool(pruned) and cells.n_layers == 1
        self.shape = (
            scipy.fft.next_fast_len(2 * g.nx - 1, real=True),
            scipy.fft.next_fast_len(2 * g.ny - 1, real=True),
        )
        px, py = self.shape
        ox = np.arange(px)
        ox = np.where(ox < g.nx, ox, ox - px)
        oy = np.arange(py)
        oy = np.where(oy < g.ny, oy, oy - py)
        table = kernel(g.cell_size_m * np.hypot(ox[:, None], oy[None, :]))
        #: the table's transform; on a volume its transform in y as Toeplitz matrices in x
        self._khat = _transform(table, g.nx, cells.n_layers > 1)
        self._k2hat = _transform(table * table, g.nx, cells.n_layers > 1)
        v = cells.vertical
        self._mix = v
        self._mix2 = None if v is None else v * v
        if v is not None:
            #: each state cell's place in a ``(n_layers, nx, py)`` stack of planes padded in y
            self._padded = (cells.layer * g.nx + cells.ix) * py + cells.iy

    def _convolve(self, vectors: np.ndarray, khat: np.ndarray, mix: np.ndarray | None
                  ) -> np.ndarray:
        if mix is not None:
            return self._convolve_volume(vectors, khat, mix)
        if self.pruned:
            return self._convolve_pruned(vectors, khat)
        c = self.cells
        nx, ny = c.grid.shape
        lead = () if mix is None else (c.n_layers,)
        vectors = np.atleast_2d(vectors)
        out = np.empty_like(vectors, dtype=float)
        for start in range(0, vectors.shape[0], self.chunk_rows):
            block = vectors[start : start + self.chunk_rows]
            k = block.shape[0]
            on_grid = np.zeros((k, c.n_layers * nx * ny))
            on_grid[:, c.flat] = block
            padded = np.zeros((k, *lead, *self.shape))
            padded[..., :nx, :ny] = on_grid.reshape(k, *lead, nx, ny)
            spec = scipy.fft.rfft2(padded)
            spec *= khat
            full = scipy.fft.irfft2(spec, s=self.shape)[..., :nx, :ny]
            if mix is not None:
                full = np.einsum("lm,kmxy->klxy", mix, full)
            out[start : start + k] = full.reshape(k, -1)[:, c.flat]
        return out

    def _convolve_pruned(self, vectors: np.ndarray, khat: np.ndarray) -> np.ndarray:
        """One layer's ``_convolve`` transforming only what is not padding: in y the ``nx``
        rows of data (padded to ``py``), then in x (padded to ``px``); back in x, then in y the
        ``nx`` rows of the result alone."""
        c = self.cells
        nx, ny = c.grid.shape
        px, py = self.shape
        vectors = np.atleast_2d(vectors)
        out = np.empty_like(vectors, dtype=float)
        for start in range(0, vectors.shape[0], self.chunk_rows):
            block = vectors[start : start + self.chunk_rows]
            k = block.shape[0]
            on_grid = np.zeros((k, nx * ny))
            on_grid[:, c.flat] = block
            spec = scipy.fft.rfft(on_grid.reshape(k, nx, ny), n=py, axis=-1)
            spec = scipy.fft.fft(spec, n=px, axis=1)
            spec *= khat
            spec = scipy.fft.ifft(spec, axis=1)[:, :nx]
            full = scipy.fft.irfft(spec, n=py, axis=-1)[..., :ny]
            out[start : start + k] = full.reshape(k, -1)[:, c.flat]
        return out

    def _planes(self, planes: np.ndarray, toeplitz: np.ndarray) -> np.ndarray:
        """Each plane of ``planes`` (``(..., nx, py)``, zero in y beyond ``ny``) convolved with
        the table whose Toeplitz matrices ``toeplitz`` are (``(py // 2 + 1, nx, nx)``, one per
        frequency in y); ``(..., nx, py)`` of which ``[..., :ny]`` is the result. In x the
        convolution is a matrix product per frequency (the padding in x is never formed)."""
        nx = self.cells.grid.nx
        lead = planes.shape[:-2]
        spec = scipy.fft.rfft(planes.reshape(-1, nx, planes.shape[-1]), axis=-1)
        spec = np.matmul(toeplitz, np.ascontiguousarray(spec.transpose(2, 1, 0)))
        spec = spec.transpose(2, 1, 0).reshape(*lead, nx, -1)
        return scipy.fft.irfft(spec, n=self.shape[1], axis=-1)

    def _convolve_volume(self, vectors: np.ndarray, khat: np.ndarray, mix: np.ndarray
                         ) -> np.ndarray:
        """A volume's ``_convolve``: the layers of a few rows transformed at once."""
        c = self.cells
        planes = c.n_layers * c.grid.nx * self.shape[1]
        vectors = np.atleast_2d(vectors)
        out = np.empty_like(vectors, dtype=float)
        for start in range(0, vectors.shape[0], self.chunk_rows):
            block = vectors[start : start + self.chunk_rows]
            k = block.shape[0]
            padded = np.zeros((k, planes))
            padded[:, self._padded] = block
            full = self._planes(padded.reshape(k, c.n_layers, c.grid.nx, -1), khat)
            mixed = np.matmul(mix, full.reshape(k, c.n_layers, -1))
            out[start : start + k] = mixed.reshape(k, -1)[:, self._padded]
        return out

    def apply(self, vectors: np.ndarray) -> np.ndarray:
        """``vectors @ K`` for a ``(k, n)`` array (``K`` is symmetric)."""
        a = self.cells.amplitude
        if a is None:
            return self._convolve(vectors, self._khat, self._mix)
        return self._convolve(np.atleast_2d(vectors) * a, self._khat, self._mix) * a

    def squared_row_sums(self) -> np.ndarray:
        """``sum_j K[i, j]^2`` for every sea cell ``i`` (the prior ``diag(K @ K)``)."""
        a = self.cells.amplitude
        if a is None:
            return self._convolve(np.ones((1, self.cells.n)), self._k2hat, self._mix2)[0]
        return self._convolve((a * a)[None, :], self._k2hat, self._mix2)[0] * a * a


def _transform(table: np.ndarray, nx: int, toeplitz: bool) -> np.ndarray:
    """The 2-D real transform of a periodic kernel table, or (``toeplitz``) its transform in y
    as ``(py // 2 + 1, nx, nx)`` Toeplitz matrices in x: ``[f, x, x'] = T_f(x - x')``."""
    if not toeplitz:
        return scipy.fft.rfft2(table)
    in_y = scipy.fft.rfft(table, axis=-1)  # (px, py // 2 + 1)
    offsets = np.arange(nx)[:, None] - np.arange(nx)[None, :]
    return np.ascontiguousarray(in_y[offsets % table.shape[0]].transpose(2, 0, 1))
