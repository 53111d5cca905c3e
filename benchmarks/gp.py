"""Benchmark of the grid GP: sequential updates against the seed's batch re-solve, and scale.

Run: ``python3 benchmarks/gp.py [--json FILE] [--quick]``

* 50 x 50 cells: the naive approach of the seed's lineage re-solves the batch posterior (mean and
  full covariance, eqs. 2.2-2.3, with the prior covariance already built and a Cholesky solve
  instead of an inverse, both in the naive side's favour) after every new observation, so its
  cost per observation is one batch solve with ``m`` observations. Ours is the cost of
  assimilating one more observation into a model that holds ``m - 1`` (and refreshing the mean
  and sd grids), median of several.
* 50 x 50, 100 x 100 and 200 x 200 cells: our time per observation with 1 000 observations
  held (``backend="auto"``, and the dense backend up to 10 000 cells), the time of
  ``variance_reduction_grid`` and the peak memory traced by ``tracemalloc`` (numpy's buffers
  included) while building the model and assimilating 1 000 observations.

BLAS threads are whatever the machine has. Figures are printed, never asserted.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import resource
import statistics
import time
import tracemalloc
from pathlib import Path

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from auvsampler.gp import ExponentialKernel, GridGP
from auvsampler.gp.cells import OceanCells
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation

NOISE_VAR_C2 = 0.005**2


def make_grid(n_side: int) -> MissionGrid:
    return MissionGrid(63.47, 7.52, n_side, n_side, 200.0)


def make_observations(grid: MissionGrid, m: int, seed: int = 0) -> list[Observation]:
    rng = np.random.default_rng(seed)
    ix = rng.integers(0, grid.nx, m)
    iy = rng.integers(0, grid.ny, m)
    values = 7.8 + 0.2 * rng.normal(size=m)
    return [
        Observation((int(a), int(b)), float(v), NOISE_VAR_C2, f"bench/{i}", float(i))
        for i, (a, b, v) in enumerate(zip(ix, iy, values, strict=True))
    ]


def naive_batch_s(prior_cov: np.ndarray, mu0: np.ndarray, cells: OceanCells,
                  obs: list[Observation]) -> float:
    """Seconds of one batch posterior solve (mean and full covariance) with these data."""
    o = np.array([cells.state_index(ob.cell) for ob in obs])
    y = np.array([ob.value_c for ob in obs])
    t0 = time.perf_counter()
    k_xo = prior_cov[:, o]
    c = k_xo[o] + NOISE_VAR_C2 * np.eye(len(o))
    cf = cho_factor(c, lower=True)
    mean = mu0 + k_xo @ cho_solve(cf, y - mu0[o])
    w = cho_solve(cf, k_xo.T)  # (m, n)
    cov = prior_cov - k_xo @ w
    elapsed = time.perf_counter() - t0
    del cov, mean
    return elapsed


def per_observation_s(gp: GridGP, extra: list[Observation]) -> float:
    """Median seconds to assimilate one observation and refresh the mean and sd grids."""
    times = []
    for ob in extra:
        t0 = time.perf_counter()
        gp.assimilate([ob])
        gp.mean_grid()
        gp.sd_grid()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_naive_vs_ours(ms: list[int], n_extra: int) -> dict:
    grid = make_grid(50)
    kernel = ExponentialKernel()
    cells = OceanCells(grid)
    prior_cov = cells.kernel_matrix(kernel)
    mu0 = np.full(cells.n, 7.8)
    obs = make_observations(grid, max(ms) + n_extra)
    rows = {}
    for m in ms:
        naive = min(naive_batch_s(prior_cov, mu0, cells, obs[:m]) for _ in range(3))
        ours = {}
        for backend in ("dense", "factor"):
            gp = GridGP(grid, 7.8, kernel, backend=backend)
            gp.assimilate(obs[: m - 1])
            ours[backend] = per_observation_s(gp, obs[m - 1 : m - 1 + n_extra])
        auto = GridGP(grid, 7.8, kernel).backend
        rows[m] = {"naive_ms": 1e3 * naive, "dense_ms": 1e3 * ours["dense"],
                   "factor_ms": 1e3 * ours["factor"], "auto_backend": auto,
                   "speedup": naive / ours[auto]}
    return rows


def bench_scale(n_side: int, backend: str, m: int, n_extra: int) -> dict:
    grid = make_grid(n_side)
    obs = make_observations(grid, m + n_extra + 1, seed=1)
    gc.collect()
    tracemalloc.start()
    t0 = time.perf_counter()
    gp = GridGP(grid, 7.8, ExponentialKernel(), backend=backend)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    gp.assimilate(obs[: m - 1])
    block_s = time.perf_counter() - t0
    per_obs_s = per_observation_s(gp, obs[m - 1 : m - 1 + n_extra])
    t0 = time.perf_counter()
    gp.variance_reduction_grid(NOISE_VAR_C2)
    vr_first_s = time.perf_counter() - t0
    gp.assimilate(obs[-1:])
    t0 = time.perf_counter()
    gp.variance_reduction_grid(NOISE_VAR_C2)
    vr_next_s = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"cells": grid.n_cells, "backend": gp.backend, "observations": gp.n_observations,
            "build_s": build_s, "first_m_block_s": block_s, "ms_per_obs": 1e3 * per_obs_s,
            "vr_first_s": vr_first_s, "vr_after_one_more_ms": 1e3 * vr_next_s,
            "peak_mb": peak / 2**20, "state_mb": gp.nbytes() / 2**20}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    parser.add_argument("--quick", action="store_true", help="fewer observations (smoke run)")
    args = parser.parse_args()
    ms = [20, 50, 100] if args.quick else [100, 500, 1000]
    m_scale = 100 if args.quick else 1000
    n_extra = 5 if args.quick else 25
    t_start = time.perf_counter()
    load_start = os.getloadavg()
    print(f"load average at start {load_start[0]:.2f} (figures are noisy on a busy machine)")

    print("50 x 50 cells (2 500), seed kernel, per observation:")
    print(f"{'m':>6} {'naive batch ms':>15} {'ours dense ms':>14} {'ours factor ms':>15} "
          f"{'auto':>7} {'speedup':>8}")
    naive = bench_naive_vs_ours(ms, n_extra)
    for m, r in naive.items():
        print(f"{m:>6} {r['naive_ms']:>15.1f} {r['dense_ms']:>14.2f} {r['factor_ms']:>15.2f} "
              f"{r['auto_backend']:>7} {r['speedup']:>7.0f}x")

    print(f"\nscale, {m_scale} observations held (vr first: variance_reduction_grid folding in "
          f"all {m_scale} observations at once; vr next: after one more observation):")
    print(f"{'cells':>7} {'backend':>8} {'ms/obs':>8} {'vr first s':>11} {'vr next ms':>11} "
          f"{'peak MB':>8} {'state MB':>9} {'build s':>8} {'block s':>8}")
    scale = {}
    for n_side, backend in ((50, "auto"), (50, "dense"), (100, "auto"), (100, "dense"),
                            (200, "auto")):
        r = bench_scale(n_side, backend, m_scale, n_extra)
        scale[(r["cells"], backend)] = r
        print(f"{r['cells']:>7} {r['backend']:>8} {r['ms_per_obs']:>8.1f} "
              f"{r['vr_first_s']:>11.2f} {r['vr_after_one_more_ms']:>11.1f} "
              f"{r['peak_mb']:>8.0f} {r['state_mb']:>9.0f} {r['build_s']:>8.2f} "
              f"{r['first_m_block_s']:>8.2f}")
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    total_s = time.perf_counter() - t_start
    load_end = os.getloadavg()
    print(f"\nprocess max RSS {rss_mb:.0f} MB; total {total_s:.0f} s; load average at end "
          f"{load_end[0]:.2f}")
    print("aims: 2 500 cells < 10 ms/obs and >= 100x the naive refit at 1 000 observations; "
          "40 000 cells < 1 s/obs within 2 GB")

    auto = {cells: r for (cells, requested), r in scale.items() if requested == "auto"}
    result = {
        "ms_per_obs": {str(c): r["ms_per_obs"] for c, r in sorted(auto.items())},
        "speedup_vs_naive": {str(m): r["speedup"] for m, r in naive.items()},
        "peak_mb": {str(c): r["peak_mb"] for c, r in sorted(auto.items())},
        "naive_vs_ours_2500": {str(m): r for m, r in naive.items()},
        "scale": [r for r in scale.values()],
        "observations_held": m_scale,
        "max_rss_mb": rss_mb,
        "total_s": total_s,
        "load_average": [load_start[0], load_end[0]],
    }
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
