"""The observation-space backends ("factor", "inverse") against the dense one, and their
storage."""

from __future__ import annotations

import numpy as np
import pytest

from auvsampler.gp import (
    ExponentialKernel,
    GridGP,
    Matern32Kernel,
    gridgp,
    model_factory,
    volume_backend,
)
from auvsampler.gp import factor as factor_module
from auvsampler.gp.cells import KernelConvolution, OceanCells
from auvsampler.gp.config import GPConfig
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation


def coastal_grid(nx: int = 30, ny: int = 24) -> MissionGrid:
    ix, iy = np.indices((nx, ny))
    land = (ix - nx) ** 2 + (iy - ny // 2) ** 2 < (nx // 4) ** 2  # a headland on the west edge
    land[0, :3] = True
    return MissionGrid(63.45, 7.5, nx, ny, 200.0, land)


def observations(grid: MissionGrid, n: int, seed: int, prefix: str = "o") -> list[Observation]:
    rng = np.random.default_rng(seed)
    sea = np.argwhere(grid.ocean)
    picks = sea[rng.integers(len(sea), size=n)]
    return [
        Observation((int(a), int(b)), 7.5 + rng.normal(0, 0.3), 2.5e-5 * (1 + rng.random()),
                    f"{prefix}{i}", float(i))
        for i, (a, b) in enumerate(picks)
    ]


@pytest.fixture
def small_blocks(monkeypatch):
    """Blocks of 16 rows, so a few dozen observations span several blocks."""
    monkeypatch.setattr(factor_module, "BLOCK_BYTES", 1)
    monkeypatch.setattr(factor_module, "MIN_BLOCK_ROWS", 16)


@pytest.mark.parametrize("kernel", [ExponentialKernel(), Matern32Kernel(0.02, 3_000.0)],
                         ids=["seed-exponential", "matern32"])
def test_factor_matches_dense(small_blocks, kernel):
    grid = coastal_grid()
    ix, iy = np.indices(grid.shape)
    prior = 7.4 + 0.004 * ix + 0.003 * iy
    obs = observations(grid, 70, seed=4)
    dense = GridGP(grid, prior, kernel, backend="dense")
    fac = GridGP(grid, prior, kernel, backend="factor")
    assert fac._state.block_rows == 16
    for gp in (dense, fac):
        for ob in obs[:25]:
            gp.assimilate([ob])
        gp.variance_reduction_grid(1e-4)  # fold part of the rows, the rest stays pending
        gp.assimilate(obs[25:])
    np.testing.assert_allclose(fac.mean_grid(), dense.mean_grid(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(fac.sd_grid(), dense.sd_grid(), rtol=0, atol=1e-9)
    for noise in (2.5e-5, 1e-2):
        # diag(S^2) = diag(K^2) - ... cancels from O(1) down to O(1e-4) C^4 at well observed
        # cells, so the factor backend agrees to ~1e-11 C^2 absolute there
        np.testing.assert_allclose(
            fac.variance_reduction_grid(noise), dense.variance_reduction_grid(noise),
            rtol=1e-8, atol=1e-10,
        )
    path = [(3, 3), (3, 4), (4, 4), (4, 4)]
    assert fac.path_variance_reduction(path, 2.5e-5) == pytest.approx(
        dense.path_variance_reduction(path, 2.5e-5), rel=1e-9
    )
    assert fac.log_marginal_likelihood() == pytest.approx(dense.log_marginal_likelihood(), abs=1e-7)
    for a, b in zip(fac.gradient_grid(), dense.gradient_grid(), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-11)


def test_factor_copies_share_full_blocks_safely(small_blocks):
    """Copies share the filled blocks of V; writing into either must never reach the other."""
    grid = coastal_grid(20, 16)
    kernel = ExponentialKernel(0.04, 3_000.0)
    base = observations(grid, 40, seed=1)  # 2.5 blocks of 16 rows
    a = GridGP(grid, 7.5, kernel, backend="factor")
    a.assimilate(base)
    a.variance_reduction_grid(1e-4)
    b = a.copy()
    assert b._state._blocks[0] is a._state._blocks[0]  # shared, not copied
    extra_a = observations(grid, 30, seed=2, prefix="a")
    extra_b = observations(grid, 30, seed=3, prefix="b")
    a.assimilate(extra_a)
    b.assimilate(extra_b)
    for gp, obs in ((a, base + extra_a), (b, base + extra_b)):
        ref = GridGP(grid, 7.5, kernel, backend="dense")
        ref.assimilate(obs)
        np.testing.assert_allclose(gp.mean_grid(), ref.mean_grid(), rtol=0, atol=1e-9)
        np.testing.assert_allclose(gp.sd_grid(), ref.sd_grid(), rtol=0, atol=1e-9)
        np.testing.assert_allclose(
            gp.variance_reduction_grid(1e-4), ref.variance_reduction_grid(1e-4),
            rtol=1e-8, atol=1e-10,
        )


@pytest.mark.parametrize("pruned", [False, True], ids=["full-transform", "pruned"])
def test_kernel_convolution_equals_matrix_product(pruned):
    grid = coastal_grid(17, 11)
    cells = OceanCells(grid)
    kernel = Matern32Kernel(0.04, 2_500.0)
    conv = KernelConvolution(cells, kernel, chunk_rows=2, pruned=pruned)
    k = cells.kernel_matrix(kernel)
    v = np.random.default_rng(0).normal(size=(3, cells.n))
    np.testing.assert_allclose(conv.apply(v), v @ k, rtol=0, atol=1e-14)
    np.testing.assert_allclose(conv.squared_row_sums(), (k * k).sum(axis=1), rtol=1e-12)


def test_auto_backend_is_dense_up_to_the_size_limit(monkeypatch):
    grid = coastal_grid(12, 10)
    n = grid.n_cells - int(grid.land.sum())
    kernel = ExponentialKernel(0.04, 1_500.0)
    obs = observations(grid, 30, seed=7)
    gp = GridGP(grid, 7.0, kernel)
    assert gp.backend_requested == "auto" and gp.backend == "dense"
    monkeypatch.setattr(gridgp, "AUTO_DENSE_MAX_CELLS", n - 1)
    big = GridGP(grid, 7.0, kernel)
    assert big.backend == "factor"
    gp.assimilate(obs)
    big.assimilate(obs)
    np.testing.assert_allclose(gp.mean_grid(), big.mean_grid(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.covariance_matrix(), big.covariance_matrix(), rtol=0,
                               atol=1e-9)


def test_factor_state_grows_with_observations_not_cells_squared():
    grid = MissionGrid(63.45, 7.5, 120, 100, 200.0)  # 12 000 cells: dense would hold 1.15 GB
    gp = GridGP(grid, 7.5, ExponentialKernel(), backend="auto")
    assert gp.backend == "factor"
    gp.assimilate(observations(grid, 20, seed=0))
    assert gp.nbytes() < 50 * 2**20
    assert np.isfinite(gp.sd_grid()).all()


def test_inverse_backend_on_one_layer_matches_dense(monkeypatch):
    """``backend="inverse"`` (L^-1 and convolutions, for a map no planner reads) gives the
    dense posterior, before and after its rows of V are dropped."""
    grid = coastal_grid()
    ix, iy = np.indices(grid.shape)
    prior = 7.4 + 0.004 * ix + 0.003 * iy
    kernel = Matern32Kernel(0.02, 3_000.0)
    obs = observations(grid, 90, seed=5)
    # rows of V kept for the first ~40 observations only, then the products go by L^-1
    monkeypatch.setattr(gridgp, "CONVOLUTION_COST_ROWS", 40)
    inv = GridGP(grid, prior, kernel, backend="inverse")
    dense = GridGP(grid, prior, kernel, backend="dense")
    assert inv.backend == "factor" and inv.backend_requested == "inverse"
    for gp in (inv, dense):
        gp.assimilate(obs[:30])
        gp.assimilate(obs[30:])
    assert inv._state._rows is None  # past the rows' budget
    np.testing.assert_allclose(inv.mean_grid(), dense.mean_grid(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(inv.sd_grid(), dense.sd_grid(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(inv.covariance_matrix(), dense.covariance_matrix(), rtol=0,
                               atol=1e-9)
    assert inv.log_marginal_likelihood() == pytest.approx(dense.log_marginal_likelihood(),
                                                          abs=1e-7)


def test_inverse_backend_holds_observations_squared_not_cells_times_observations(monkeypatch):
    monkeypatch.setattr(gridgp, "CONVOLUTION_COST_ROWS", 100)  # rows of V dropped past 100
    grid = MissionGrid(63.45, 7.5, 120, 100, 200.0)  # 12 000 cells
    kernel = ExponentialKernel(0.04, 3_000.0)
    obs = observations(grid, 600, seed=2)
    fac = GridGP(grid, 7.5, kernel, backend="factor")
    inv = GridGP(grid, 7.5, kernel, backend="inverse")
    for gp in (fac, inv):
        gp.assimilate(obs)
    assert fac.nbytes() > 50 * 2**20  # 600 rows of 12 000 cells
    assert inv.nbytes() < 5 * 2**20  # L^-1: 600 x 600
    np.testing.assert_allclose(inv.mean_grid(), fac.mean_grid(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(inv.sd_grid(), fac.sd_grid(), rtol=0, atol=1e-9)


def test_unknown_backend_is_refused_by_name():
    with pytest.raises(ValueError, match="backend must be one of auto, dense, factor or inverse"):
        GridGP(coastal_grid(8, 6), 7.5, ExponentialKernel(), backend="sparse")


@pytest.mark.parametrize("backend, cells_limit, expected", [
    ("auto", "below", "inverse"),  # a large layer: the map-only model holds L^-1
    ("auto", "above", "auto"),  # dense fits: as the vehicles'
    ("factor", "below", "inverse"),  # the same observation-space posterior
    ("factor", "above", "factor"),  # a small layer: as the vehicles'
    ("dense", "below", "dense"),  # a dense map chosen is kept
])
def test_map_only_model_holds_the_inverse_where_auto_would_hold_factor_rows(
        monkeypatch, backend, cells_limit, expected):
    grid = coastal_grid(12, 10)
    n = int(grid.ocean.sum())
    monkeypatch.setattr(model_factory, "AUTO_DENSE_MAX_CELLS",
                        n - 1 if cells_limit == "below" else n)
    build = model_factory.model_builder(GPConfig(backend=backend), grid, np.full(grid.shape, 7.5),
                                        None)
    assert build().backend_requested == backend
    assert build(map_only=True).backend_requested == expected


def test_inverse_backend_copies_share_packed_rows_safely(monkeypatch):
    """On one layer the rows of V are packed into shared buffers; a copy and its original
    assimilating different cells never see each other's rows."""
    monkeypatch.setattr(volume_backend, "PACKED_ROWS", 16)
    grid = coastal_grid(20, 16)
    kernel = ExponentialKernel(0.04, 3_000.0)
    base = observations(grid, 40, seed=1)  # 2.5 buffers of 16 rows
    a = GridGP(grid, 7.5, kernel, backend="inverse")
    a.assimilate(base)
    b = a.copy()
    assert b._state._rows[0] is a._state._rows[0]  # full buffers shared, not copied
    extra_a = observations(grid, 30, seed=2, prefix="a")
    extra_b = observations(grid, 30, seed=3, prefix="b")
    a.assimilate(extra_a)
    b.assimilate(extra_b)
    for gp, obs in ((a, base + extra_a), (b, base + extra_b)):
        assert gp._state._rows is not None  # still by the packed rows
        ref = GridGP(grid, 7.5, kernel, backend="dense")
        ref.assimilate(obs)
        np.testing.assert_allclose(gp.mean_grid(), ref.mean_grid(), rtol=0, atol=1e-9)
        np.testing.assert_allclose(gp.sd_grid(), ref.sd_grid(), rtol=0, atol=1e-9)
        # covariance rows read the packed rows back
        np.testing.assert_allclose(gp.covariance_matrix(), ref.covariance_matrix(), rtol=0,
                                   atol=1e-9)
