"""Benchmark of the learning GP on a volume: a two-vehicle 3-D mission's map, one cell at a time.

Run: ``python3 benchmarks/volume_gp.py [--observations N] [--threads K] [--mean-only]
[--json FILE]``

A 6-layer 50 x 50 grid (15 000 state cells) and a :class:`~auvsampler.gp.online.LearningGP`
with an amplitude covariate, as ``auvsampler sim`` builds it. Two vehicles fly lawnmower lines
(one per half) yo-yoing through the layers; their observations arrive alternately, one cell at
a time (1 600 by default, the combined map of a 13 h mission), with the refits of the learning
schedule, and ``variance_reduction_grid`` is read every 10 observations as a planner would.
Each read is timed in two parts: folding the pending observations into the posterior (read by
``total_variance_c2``) and the reduction itself. BLAS runs with one thread unless ``--threads``
says otherwise (the simulator runs its GP with one). Figures are printed, never asserted; the
total's CPU time (of every thread) is less sensitive than wall time to other processes.
``--mean-only`` reads the mean instead of the reduction (a map only scored, as the combined
map of a mission).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from auvsampler.gp.online import LearningGP
from auvsampler.gp.online_fit import Hyperparameters
from auvsampler.grid import MissionGrid
from auvsampler.model import Observation

DEPTHS_M = (0.5, 2.0, 5.0, 10.0, 20.0, 35.0)
NOISE_VAR_C2 = 1e-6
READ_EVERY = 10


def make_grid() -> MissionGrid:
    return MissionGrid(63.47, 7.52, 50, 50, 200.0, depths_m=DEPTHS_M)


def truth_c(grid: MissionGrid) -> np.ndarray:
    """A smooth stratified field ``(n_layers, nx, ny)``: a front and an eddy over a thermocline."""
    x, y = np.meshgrid(np.arange(grid.nx), np.arange(grid.ny), indexing="ij")
    z = np.asarray(grid.depths_m)[:, None, None]
    front = 0.4 * np.tanh((x - 20 - 0.3 * y) / 6.0)
    eddy = 0.3 * np.exp(-((x - 35) ** 2 + (y - 15) ** 2) / 60.0)
    return 12.0 - 2.0 * np.tanh(z / 15.0) + (front + eddy) * np.exp(-z / 20.0)


def covariate(grid: MissionGrid) -> np.ndarray:
    """A standardised per-cell covariate (where the prior is expected to be wrong)."""
    x, y = np.meshgrid(np.arange(grid.nx), np.arange(grid.ny), indexing="ij")
    z = np.exp(-((x - 20 - 0.3 * y) / 8.0) ** 2)
    return (z - z.mean()) / z.std()


def track(grid: MissionGrid, half: int, n: int) -> list[tuple[int, int, int]]:
    """``n`` cells ``(layer, ix, iy)`` of a lawnmower over one half (lines along ix, 2 cells
    apart), yo-yoing through the layers (10 cells per dive and climb)."""
    rows = range(half * grid.ny // 2, (half + 1) * grid.ny // 2, 2)
    path = []
    for k, iy in enumerate(rows):
        xs = range(grid.nx) if k % 2 == 0 else range(grid.nx - 1, -1, -1)
        path.extend((ix, iy) for ix in xs)
    period = 2 * (grid.n_layers - 1)
    out = []
    for i in range(n):
        ix, iy = path[i % len(path)]
        phase = (i // 2) % period
        out.append((min(phase, period - phase), ix, iy))
    return out


def observations(grid: MissionGrid, n: int) -> list[Observation]:
    truth = truth_c(grid)
    tracks = [track(grid, 0, (n + 1) // 2), track(grid, 1, n // 2)]
    out = []
    for i in range(n):
        k, ix, iy = tracks[i % 2][i // 2]
        out.append(Observation((ix, iy), float(truth[k, ix, iy]), NOISE_VAR_C2,
                               f"v{i % 2}/{i // 2}", 30.0 * i, layer=k))
    return out


def run(n_obs: int, mean_only: bool = False) -> dict:
    grid = make_grid()
    truth = truth_c(grid)
    prior = truth.mean(axis=(1, 2), keepdims=True) * np.ones(grid.volume_shape)
    start = Hyperparameters(0.05, 3000.0, NOISE_VAR_C2, beta=1.0, vertical_range_m=8.0)
    obs = observations(grid, n_obs)
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    model = LearningGP(grid, prior, "matern32", start, covariate(grid), backend="factor")
    build_s = time.perf_counter() - t0
    assim_s = fold_s = fold_refit_s = reduce_s = reduce_refit_s = 0.0
    n_refits = 0
    for i, ob in enumerate(obs, 1):
        t0 = time.perf_counter()
        model.assimilate([ob])
        assim_s += time.perf_counter() - t0
        if i % READ_EVERY and i != n_obs:
            continue
        after_refit = len(model.refits) > n_refits
        n_refits = len(model.refits)
        t0 = time.perf_counter()
        model.total_variance_c2()
        t1 = time.perf_counter()
        if mean_only:
            model.mean_grid()
        else:
            model.variance_reduction_grid(NOISE_VAR_C2)
        t2 = time.perf_counter()
        if after_refit:
            fold_refit_s += t1 - t0
            reduce_refit_s += t2 - t1
        else:
            fold_s += t1 - t0
            reduce_s += t2 - t1
    cpu_s = time.process_time() - cpu0
    fit_s = sum(r.seconds for r in model.refits)
    mae_c = float(np.nanmean(np.abs(model.mean_grid() - truth)))
    return {
        "observations": n_obs, "state_cells": model.n_sea_cells, "refits": len(model.refits),
        "build_s": build_s, "assimilate_s": assim_s, "refit_fit_s": fit_s,
        "fold_after_refit_s": fold_refit_s, "reduction_after_refit_s": reduce_refit_s,
        "fold_other_s": fold_s, "reduction_other_s": reduce_s,
        "total_s": build_s + assim_s + fold_s + fold_refit_s + reduce_s + reduce_refit_s,
        "cpu_s": cpu_s, "model_mb": model.nbytes() / 2**20, "final_mae_c": mae_c,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--observations", type=int, default=1600)
    parser.add_argument("--threads", type=int, default=1, help="BLAS threads (default 1)")
    parser.add_argument("--mean-only", action="store_true",
                        help="read the mean every 10 observations, not the reduction")
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    with threadpool_limits(limits=args.threads):
        r = run(args.observations, args.mean_only)
    r["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    r["load_average"] = [load, os.getloadavg()[0]]
    r["blas_threads"] = args.threads
    print(f"{r['observations']} observations into a {len(DEPTHS_M)} x 50 x 50 learning GP "
          f"({r['state_cells']} state cells, {r['refits']} refits), "
          f"{'mean' if args.mean_only else 'variance_reduction'} every {READ_EVERY}; BLAS "
          f"threads {args.threads}; load average {load:.2f} -> {r['load_average'][1]:.2f}")
    print(f"  build                           {r['build_s']:8.2f} s")
    print(f"  assimilate (refit fits incl.)   {r['assimilate_s']:8.2f} s  "
          f"(fits {r['refit_fit_s']:.2f} s)")
    print(f"  fold into posterior, post-refit {r['fold_after_refit_s']:8.2f} s")
    what = "mean     " if args.mean_only else "reduction"
    print(f"  {what}, post-refit           {r['reduction_after_refit_s']:8.2f} s")
    print(f"  fold into posterior, other      {r['fold_other_s']:8.2f} s")
    print(f"  {what}, other                {r['reduction_other_s']:8.2f} s")
    print(f"  total                           {r['total_s']:8.2f} s  (CPU {r['cpu_s']:.2f} s)")
    print(f"  model state {r['model_mb']:.0f} MB, process max RSS {r['max_rss_mb']:.0f} MB, "
          f"final MAE {r['final_mae_c']:.3e} C")
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
