"""Planner time per decision at 50 x 50 and 100 x 100 cells (greedy and look-ahead).

The field model is the real :class:`auvsampler.gp.GridGP` (seed hyperparameters) when it can be
imported, else the dense reference GP of the tests. A vehicle track covering about a tenth of
the cells is assimilated first; before each timed decision one more observation is assimilated
(outside the timer), so the model's cached grids are cold as in a mission. The time spent
inside model calls is reported separately from the planner's own work.

    python3 benchmarks/planner.py [--decisions 5] [--sizes 50 100] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from auvsampler.grid import MissionGrid
from auvsampler.model import Observation
from auvsampler.planner import PlannerConfig, PlannerState, build_planner

AREA_M = 10_000.0

CASES = {
    "greedy": {"planner": "greedy", "objective": "max_temperature",
               "uncertainty_cap_sd_c": 0.09},
    "greedy_variance_reduction": {"planner": "greedy", "objective": "variance_reduction"},
    "lookahead": {"planner": "lookahead", "objective": "variance_reduction"},
    "lookahead_mix": {"planner": "lookahead", "objective": "mix",
                      "mix": {"variance_reduction": 1.0, "max_abs_gradient": 0.5}},
}


class TimedModel:
    """Forwards to a field model and adds up the time spent in its methods."""

    def __init__(self, model) -> None:
        self._model = model
        self.grid = model.grid
        self.seconds = 0.0

    def _timed(self, name, *args):
        t0 = time.perf_counter()
        try:
            return getattr(self._model, name)(*args)
        finally:
            self.seconds += time.perf_counter() - t0

    def mean_grid(self):
        return self._timed("mean_grid")

    def sd_grid(self):
        return self._timed("sd_grid")

    def gradient_grid(self):
        return self._timed("gradient_grid")

    def variance_reduction_grid(self, noise_var_c2):
        return self._timed("variance_reduction_grid", noise_var_c2)

    def path_variance_reduction(self, cells, noise_var_c2):
        return self._timed("path_variance_reduction", cells, noise_var_c2)

    def __getattr__(self, name):
        # the shared path reductions of a GridGP, timed like the other model calls
        if name not in ("path_prefixes", "path_state_indices"):
            raise AttributeError(name)
        method = getattr(self._model, name)
        if name == "path_state_indices":
            return lambda *args: self._timed(name, *args)
        return lambda: _TimedReductions(self, method())


class _TimedReductions:
    """A model's shared path reductions, their time added to the model's."""

    def __init__(self, timed: TimedModel, reductions) -> None:
        self._timed_model = timed
        self._reductions = reductions

    def _call(self, name, *args):
        t0 = time.perf_counter()
        try:
            return getattr(self._reductions, name)(*args)
        finally:
            self._timed_model.seconds += time.perf_counter() - t0

    def variance(self, base, legs, noise_var_c2):
        return self._call("variance", base, legs, noise_var_c2)

    def sd(self, base, legs, noise_var_c2):
        return self._call("sd", base, legs, noise_var_c2)


def truth_field(grid: MissionGrid) -> np.ndarray:
    """A smooth synthetic temperature field (C) with a warm streak and a cold patch."""
    ix, iy = np.indices(grid.shape)
    x, y = ix / grid.nx, iy / grid.ny
    return (7.6 + 0.3 * np.sin(2.1 * math.pi * x + 0.7) * np.cos(1.3 * math.pi * y)
            + 0.4 * np.exp(-((x - 0.7) ** 2 + (y - 0.3) ** 2) / 0.02)
            - 0.3 * np.exp(-((x - 0.2) ** 2 + (y - 0.8) ** 2) / 0.01))


def make_model(grid: MissionGrid, prior_mean: np.ndarray, backend: str):
    """The real GridGP if importable, else the tests' dense reference GP."""
    try:
        from auvsampler.gp import GPConfig, build_gp
    except ImportError:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        from planner_support import DenseGP

        return DenseGP(grid, prior_mean, 0.04, 14_000.0), "reference DenseGP (tests)"
    model = build_gp(GPConfig(backend=backend), grid, prior_mean)
    return model, f"GridGP ({model.backend})"


def observe(model, cell, value_c, k: int) -> None:
    if hasattr(model, "assimilate"):
        model.assimilate([Observation(cell, float(value_c), 2.5e-5, f"bench/{k}", float(k))])
    else:
        model.observe(cell, float(value_c))


def lawnmower_track(grid: MissionGrid, fraction: float) -> list[tuple[int, int]]:
    """North-south lines four cells apart from the east edge until ``fraction`` is covered."""
    out = []
    for ix in range(0, grid.nx, 4):
        column = range(grid.ny) if (ix // 4) % 2 == 0 else range(grid.ny - 1, -1, -1)
        for iy in column:
            out.append((ix, iy))
            if len(out) >= fraction * grid.n_cells:
                return out
    return out


def bench_size(n: int, decisions: int, backend: str, rng: np.random.Generator) -> dict:
    grid = MissionGrid(63.47, 7.52, n, n, AREA_M / n)
    truth = truth_field(grid)
    prior = np.full(grid.shape, float(truth.mean()))
    model, model_name = make_model(grid, prior, backend)
    track = lawnmower_track(grid, 0.1)
    t0 = time.perf_counter()
    if hasattr(model, "assimilate"):
        model.assimilate([Observation(c, float(truth[c]), 2.5e-5, f"track/{k}", float(k))
                          for k, c in enumerate(track)])
    else:
        for c in track:
            model.observe(c, truth[c])
    setup_s = time.perf_counter() - t0
    visited = np.zeros(grid.shape, bool)
    for c in track:
        visited[c] = True
    starts = [track[-1]] + [(int(rng.integers(n // 2, n)), int(rng.integers(0, n)))
                            for _ in range(decisions - 1)]
    results = {}
    for case, table in CASES.items():
        planner = build_planner(PlannerConfig.from_dict(table), grid, 0, 2)
        total, model_s, evaluations = [], [], []
        for k, start in enumerate(starts):
            extra = (int(rng.integers(0, n)), int(rng.integers(0, n)))
            observe(model, extra, truth[extra], 10_000 * (1 + len(results)) + k)
            visited[extra] = True
            timed = TimedModel(model)
            state = PlannerState(start, timed, visited, 60, {"auv-2": (n // 4, n // 4)},
                                 {"auv-2": (0.0, 0.0)})
            t1 = time.perf_counter()
            decision = planner.decide(state)
            total.append(time.perf_counter() - t1)
            model_s.append(timed.seconds)
            evaluations.append(getattr(planner, "last_evaluations", 0))
            if decision.stop_reason is not None:
                raise RuntimeError(f"{case} stopped: {decision.stop_reason}")
        results[case] = {
            "ms_per_decision": 1e3 * float(np.mean(total)),
            "model_ms_per_decision": 1e3 * float(np.mean(model_s)),
            "plans_evaluated": float(np.mean(evaluations)),
        }
    return {"cells": grid.n_cells, "model": model_name, "setup_s": setup_s,
            "observations": len(track) + len(CASES) * decisions, "cases": results}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 100],
                        help="grid side lengths in cells (default 50 100)")
    parser.add_argument("--decisions", type=int, default=5, help="timed decisions per case")
    parser.add_argument("--gp-backend", default="auto", choices=["auto", "dense", "factor"])
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args(argv)
    if args.decisions < 1 or any(s < 4 for s in args.sizes):
        parser.error("need at least one decision and grids of at least 4 x 4 cells")
    rng = np.random.default_rng(0)
    runs = [bench_size(n, args.decisions, args.gp_backend, rng) for n in args.sizes]
    print(f"{'case':28s} {'cells':>6s} {'ms/decision':>12s} {'model ms':>9s} {'plans':>6s}")
    for run in runs:
        for case, r in run["cases"].items():
            print(f"{case:28s} {run['cells']:6d} {r['ms_per_decision']:12.1f} "
                  f"{r['model_ms_per_decision']:9.1f} {r['plans_evaluated']:6.0f}")
    for run in runs:
        print(f"# {run['cells']} cells: {run['model']}, {run['observations']} observations, "
              f"setup {run['setup_s']:.1f} s")
    if args.json:
        out = {
            "ms_per_decision": {case: {str(r["cells"]): r["cases"][case]["ms_per_decision"]
                                       for r in runs} for case in CASES},
            "model_ms_per_decision": {
                case: {str(r["cells"]): r["cases"][case]["model_ms_per_decision"] for r in runs}
                for case in CASES
            },
            "runs": runs,
            "time_budget_s": PlannerConfig().time_budget_s,
        }
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
