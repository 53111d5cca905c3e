"""Horizontal interpolation: bilinear (the default) and cubic, as a user reading a coarse model
on a finer grid relies on them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from oceanserver import INTERPOLATIONS, open_field
from oceanserver.field import LAND
from tests.ocean_variants import embedded_ocean, write_sinmod

SURFACE_M = 0.5


def _quadratic(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """A smooth field of the node indices, curved enough that bilinear misses it by ~0.01 C."""
    return 8.0 + 0.03 * i - 0.02 * j + 0.004 * (i - 15.0) ** 2 - 0.006 * (i - 15.0) * (j - 12.0) \
        + 0.005 * (j - 12.0) ** 2


@pytest.fixture(scope="module")
def quadratic_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The embedded field's geometry (land, bottom, grid) with a quadratic temperature."""
    ocean = embedded_ocean()
    nt, nz, ny, nx = ocean.temperature_c.shape
    jj, ii = np.mgrid[0:ny, 0:nx]
    quad = _quadratic(ii.astype(float), jj.astype(float))
    ocean.temperature_c = np.where(np.isnan(ocean.temperature_c), np.nan,
                                   np.broadcast_to(quad, ocean.temperature_c.shape))
    return write_sinmod(ocean, tmp_path_factory.mktemp("interp") / "quadratic.nc")


def _sample(path: Path, kind: str, fi: np.ndarray, fj: np.ndarray) -> tuple[np.ndarray, ...]:
    with open_field(path, kind) as f:
        lat, lon = f.grid_position_latlon_deg(fi, fj)
        s = f.sample(["temperature"], lat, lon, np.full(fi.shape, SURFACE_M),
                     np.full(fi.shape, f.time_posix_s[0]))
        return s.values["temperature"], s.status


def _open_sea_points(path: Path, n: int, rng: np.random.Generator, margin: int = 2
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Fractional node positions whose 4 x 4 nodes are all sea and deeper than the surface."""
    with open_field(path) as f:
        sea = np.isfinite(f.bathymetry_m) & (f.bathymetry_m > SURFACE_M)
        ny, nx = sea.shape
    fi, fj = [], []
    while len(fi) < n:
        i, j = rng.uniform(margin, nx - 1 - margin), rng.uniform(margin, ny - 1 - margin)
        i0, j0 = int(i), int(j)
        if sea[j0 - 1 : j0 + 3, i0 - 1 : i0 + 3].all():
            fi.append(i)
            fj.append(j)
    return np.array(fi), np.array(fj)


def test_choices_and_a_bad_name(quadratic_file: Path) -> None:
    assert INTERPOLATIONS == ("linear", "cubic")
    with pytest.raises(ValueError, match="linear, cubic.*'spline'"):
        open_field(quadratic_file, "spline")


def test_cubic_passes_through_the_nodes(quadratic_file: Path) -> None:
    fi, fj = _open_sea_points(quadratic_file, 40, np.random.default_rng(1))
    fi, fj = np.floor(fi), np.floor(fj)
    lin, _ = _sample(quadratic_file, "linear", fi, fj)
    cub, _ = _sample(quadratic_file, "cubic", fi, fj)
    np.testing.assert_allclose(cub, lin, rtol=0, atol=1e-12)


def test_cubic_reproduces_a_quadratic_field_bilinear_does_not(quadratic_file: Path) -> None:
    fi, fj = _open_sea_points(quadratic_file, 200, np.random.default_rng(2))
    exact = _quadratic(fi, fj)
    lin, _ = _sample(quadratic_file, "linear", fi, fj)
    cub, _ = _sample(quadratic_file, "cubic", fi, fj)
    # the file holds float32: the nodes are rounded by ~5e-7 C
    assert np.abs(cub - exact).max() < 2e-5
    assert np.abs(lin - exact).max() > 1e-3


def test_cubic_slope_is_continuous_across_node_lines(quadratic_file: Path) -> None:
    """Bilinear's slope jumps at every node line (the ripple a fine grid sees); cubic's does
    not."""
    fi, fj = _open_sea_points(quadratic_file, 30, np.random.default_rng(3))
    fi = np.floor(fi)  # on a node line across x
    h = 1e-3

    def jump(kind: str) -> np.ndarray:
        left = _sample(quadratic_file, kind, fi - h, fj)[0]
        mid = _sample(quadratic_file, kind, fi, fj)[0]
        right = _sample(quadratic_file, kind, fi + h, fj)[0]
        return np.abs((right - mid) / h - (mid - left) / h)

    assert np.median(jump("linear")) > 5e-3   # the second difference 0.008 per node
    assert jump("cubic").max() < 1e-3


def test_next_to_land_cubic_is_bilinear_and_every_status_is_the_same() -> None:
    """Land, the bottom and the domain edge are judged alike; where a stencil of 4 x 4 nodes
    reaches land the value is the bilinear one, so no land value enters a result."""
    path = Path(__file__).resolve().parents[2] / "src" / "auvsampler" / "data" / \
        "samples_2016.01.14.nc"
    rng = np.random.default_rng(4)
    with open_field(path) as f:
        nx, ny = f.nx, f.ny
        bathy = f.bathymetry_m
    fi, fj = rng.uniform(-0.6, nx - 0.4, 4000), rng.uniform(-0.6, ny - 0.4, 4000)
    lin, lin_status = _sample(path, "linear", fi, fj)
    cub, cub_status = _sample(path, "cubic", fi, fj)
    assert list(lin_status) == list(cub_status)
    assert (lin_status == LAND).any()
    i0 = np.clip(np.floor(fi).astype(int), 0, nx - 2)
    j0 = np.clip(np.floor(fj).astype(int), 0, ny - 2)
    land = ~(np.isfinite(bathy) & (bathy > SURFACE_M))
    near_land = np.array([land[max(j - 1, 0) : j + 3, max(i - 1, 0) : i + 3].any()
                          for i, j in zip(i0, j0, strict=True)])
    valued = np.isfinite(lin)
    assert (near_land & valued).sum() > 50
    np.testing.assert_array_equal(cub[near_land & valued], lin[near_land & valued])
    assert np.isnan(cub[~valued]).all()
    assert (cub[~near_land & valued] != lin[~near_land & valued]).mean() > 0.9


def test_one_point_is_the_batch_value(quadratic_file: Path) -> None:
    fi, fj = _open_sea_points(quadratic_file, 5, np.random.default_rng(5))
    batch, _ = _sample(quadratic_file, "cubic", fi, fj)
    with open_field(quadratic_file, "cubic") as f:
        for k in range(fi.size):
            lat, lon = f.grid_position_latlon_deg(fi[k], fj[k])
            one = f.sample(["temperature"], float(lat), float(lon), SURFACE_M,
                           float(f.time_posix_s[0]))
            assert one.values["temperature"][0] == pytest.approx(batch[k], abs=1e-12)
