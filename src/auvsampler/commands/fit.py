"""``auvsampler fit``: maximum-likelihood GP hyperparameters next to the thesis's defaults."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from auvsampler import default_data_file
from auvsampler.commands._errors import UsageError
from auvsampler.commands._grid_options import add_grid_arguments
from auvsampler.commands._paths import data_file, input_dir, output_file
from auvsampler.commands._types import int_range, non_negative_int
from auvsampler.gp import (
    KERNELS,
    THESIS_NOISE_VAR_C2,
    THESIS_RANGE_M,
    THESIS_VARIANCE_C2,
    FitResult,
    fit_from_observations,
    fit_from_time_steps,
)
from auvsampler.model import Observation

NAME = "fit"
HELP = "fit the GP's variance, range and noise by maximum likelihood and compare with the thesis's"

METHODS = ("anomalies", "trend")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_grid_arguments(parser)
    parser.add_argument("--run", metavar="DIR", default=None,
                        help="fit instead on the observations of a run folder (cells.csv) "
                        "around its prior (fields.npz)")
    parser.add_argument("--kernel", choices=sorted(KERNELS), default=None,
                        help="kernel to fit (default: both)")
    parser.add_argument("--method", choices=(*METHODS, "both"), default="both",
                        help="time-step data: 'anomalies' (steps around their time mean, the "
                        "prior's error), 'trend' (time-mean field around a quadratic trend) "
                        "or both (default)")
    parser.add_argument("--max-points", type=int_range(10), default=500,
                        help="cells used in the likelihood, a fixed random subset, at least 10 "
                        "(default 500)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seed of the cell subset, a whole number >= 0")
    parser.add_argument("--json", metavar="FILE", default=None,
                        help="also write the results as JSON")


def _fit_time_steps(args: argparse.Namespace, kernels: list[str]) -> tuple[str, list[FitResult]]:
    from auvsampler.mission import mission_grid, temperature_steps_c
    from oceanserver import open_field

    data = data_file(args.data, "--data") if args.data else default_data_file()
    field = open_field(data, args.interpolation)
    try:
        grid = mission_grid(field, args.nx, args.ny, args.cell_size_m, args.centre, args.depth_m)
        steps = temperature_steps_c(field, grid, args.depth_m)
    except ValueError as exc:
        raise UsageError(f"{exc} (see --centre, --nx, --ny, --cell-size-m, --depth-m)") from None
    finally:
        field.close()
    if not grid.ocean.any():
        raise UsageError(f"the {grid.nx} x {grid.ny} grid has no sea cell at {args.depth_m:g} m "
                         "(see --centre, --nx, --ny, --cell-size-m, --depth-m)")
    methods = list(METHODS) if args.method == "both" else [args.method]
    if steps.shape[0] < 2 and "anomalies" in methods:
        methods.remove("anomalies")
        print("note: the file has one time step; anomalies need two or more", file=sys.stderr)
        if not methods:
            raise UsageError(f"--method anomalies: {data} has one time step; use --method "
                             "trend")
    results = [
        fit_from_time_steps(grid, steps, k, m, max_points=args.max_points, seed=args.seed)
        for m in methods
        for k in kernels
    ]
    header = (
        f"data    {data}\n"
        f"grid    {grid.nx} x {grid.ny} cells of {grid.cell_size_m:g} m at {args.depth_m:g} m "
        f"depth, {int(grid.ocean.sum())} sea cells, {steps.shape[0]} time steps"
    )
    return header, results


def _fit_run(args: argparse.Namespace, kernels: list[str]) -> tuple[str, list[FitResult]]:
    from auvsampler.runs import FIELDS_FILE, RunFolder

    run = RunFolder.load(args.run)
    if run.prior_c is None or not np.isfinite(run.prior_c[run.grid.ocean]).all():
        raise UsageError(f"--run {args.run} has no prior ({FIELDS_FILE} is missing or holds no "
                         "prior); give a run folder written by `auvsampler sim` or `run`")
    c = run.cells.where(run.cells["layer"] == 0)  # the layer a one-layer map holds
    if len(c["ix"]) == 0:
        raise UsageError(f"--run {args.run} holds no observations (cells.csv is empty); give "
                         "the folder of a run that sampled")
    obs = [
        Observation((int(ix), int(iy)), float(v), float(r), str(sid), float(t))
        for ix, iy, v, r, sid, t in zip(
            c["ix"], c["iy"], c["value_c"], c["noise_var_c2"], c["sample_id"], c["time_s"],
            strict=True,
        )
    ]
    unique = list({o.sample_id: o for o in obs}.values())  # a peer's copy counts once
    results = [
        fit_from_observations(run.grid, unique, run.prior_c, k, max_points=args.max_points,
                              seed=args.seed)
        for k in kernels
    ]
    header = (
        f"run     {args.run}\n"
        f"grid    {run.grid.nx} x {run.grid.ny} cells of {run.grid.cell_size_m:g} m, "
        f"{len(unique)} observations"
    )
    return header, results


def _table(results: list[FitResult]) -> str:
    head = (f"{'data':<14} {'kernel':<12} {'variance_c2':>11} {'sd_c':>7} {'range_m':>9} "
            f"{'noise_var_c2':>12} {'loglik':>10} {'seed loglik':>11}  {'points':>6}")
    lines = [head, "-" * len(head)]
    for r in results:
        kind = r.method or "data"
        flags = f"  (at bound: {', '.join(r.at_bound)})" if r.at_bound else ""
        lines.append(
            f"{kind:<14} {r.kernel:<12} {r.variance_c2:>11.3e} {math.sqrt(r.variance_c2):>7.4f} "
            f"{r.range_m:>9.0f} {r.noise_var_c2:>12.2e} {r.log_likelihood:>10.1f} "
            f"{r.default_log_likelihood:>11.1f}  {r.n_points:>6}{flags}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    kernels = [args.kernel] if args.kernel else sorted(KERNELS)
    if args.run is not None:
        input_dir(args.run, "--run")
    if args.json:
        output_file(args.json, "--json", "fit.json")
    t0 = time.perf_counter()
    header, results = (_fit_run if args.run else _fit_time_steps)(args, kernels)
    elapsed = time.perf_counter() - t0
    print(header)
    print(_table(results))
    print(f"the thesis's defaults (Alnæs 2020): exponential, variance_c2 "
          f"{THESIS_VARIANCE_C2:g}, range_m {THESIS_RANGE_M:g}, "
          f"noise_var_c2 {THESIS_NOISE_VAR_C2:g} (tau 0.005 C)")
    print("anomalies: the time steps around their mean (what the time-mean prior gets wrong); "
          "trend: the time-mean field around a quadratic trend (its spatial structure); "
          "loglik in nats on the same cells")
    print(f"fitted in {elapsed:.1f} s")
    if args.json:
        out = {"source": header.splitlines()[0].split(None, 1)[1],
               "results": [r.as_dict() for r in results],
               "seed_defaults": {"kernel": "exponential", "variance_c2": THESIS_VARIANCE_C2,
                                 "range_m": THESIS_RANGE_M, "noise_var_c2": THESIS_NOISE_VAR_C2}}
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1, default=str) + "\n")
    return 0
