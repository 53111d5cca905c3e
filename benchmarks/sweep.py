"""Wall time of a replicate sweep on the local Dask cluster against the same runs in sequence.

The thesis's 12 scenarios x N seeds (sweep defaults: sensor noise where a scenario has none,
launch jitter) are run twice, each into its own temporary folder: once with
``auvsampler.sweep.execute`` on a ``LocalCluster`` (one single-threaded worker process per
core), once one after another in this process. Prints both wall times and the speed-up; checks
(and prints, never asserts) that both produced the same results.

    python3 benchmarks/sweep.py --hours 1 --seeds 10 --json sweep-bench.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from auvsampler.drive.simulated import run_mission
from auvsampler.mission.scenarios import THESIS
from auvsampler.sweep.execute import execute, open_client
from auvsampler.sweep.plan import build_plan, run_dir

VOLATILE = {"wall_seconds", "speedup_vs_real_time", "per_vehicle"}


def _result_key(summary: dict) -> dict:
    """The summary without timings (per-vehicle figures kept apart from planning time)."""
    out = {k: v for k, v in summary.items() if k not in VOLATILE}
    out["per_vehicle"] = {name: {k: v for k, v in pv.items() if k != "planning_time_s"}
                          for name, pv in summary.get("per_vehicle", {}).items()}
    return out


def _close(a: object, b: object, rel: float = 1e-9) -> bool:
    """Equal, numbers within ``rel`` (BLAS thread counts change the last bits of sums)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k], rel) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y, rel) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=rel, abs_tol=1e-15)
    return a == b


def _read_summary(path: Path) -> dict | None:
    try:
        return json.loads((path / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--hours", type=float, help="mission hours (default: 13, the "
                        "scenarios' own)")
    parser.add_argument("--seeds", type=int, default=10, help="seeds per scenario (default 10)")
    parser.add_argument("--workers", type=int, help="local cluster workers (default: cores)")
    parser.add_argument("--scenarios", nargs="+", default=list(THESIS),
                        help="scenarios (default: the 12 thesis scenarios)")
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = parser.parse_args(argv)

    workers = args.workers or os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="sweep-bench-") as tmp:
        cluster_dir, serial_dir = Path(tmp) / "cluster", Path(tmp) / "serial"
        plan = build_plan(args.scenarios, args.seeds, cluster_dir, hours=args.hours)
        n = len(plan.runs)
        hours = args.hours if args.hours is not None else plan.runs[0].mission.duration_h
        print(f"{len(plan.cases)} scenarios x {args.seeds} seeds = {n} runs of {hours:g} h; "
              f"{workers} worker(s); {os.cpu_count()} core(s)", flush=True)

        t0 = time.perf_counter()
        with open_client(n_workers=workers) as client:
            t_up = time.perf_counter()
            outcome = execute(plan.runs, client, cluster_dir, progress=False)
            t_done = time.perf_counter()
        startup_s, cluster_run_s = t_up - t0, t_done - t_up
        cluster_total_s = time.perf_counter() - t0
        print(f"cluster: {cluster_total_s:.1f} s ({startup_s:.1f} s start-up); "
              f"{len(outcome.failed)} failed", flush=True)

        serial_failed = 0
        t1, cpu1 = time.perf_counter(), time.process_time()
        for spec in plan.runs:
            target = run_dir(serial_dir, spec.case, spec.seed)
            try:
                run_mission(spec.mission, target, overwrite=True)
            except Exception as exc:  # a failing run is counted, as the sweep does
                serial_failed += 1
                print(f"serial: {spec.case} seed {spec.seed} failed: {exc}", file=sys.stderr)
        serial_s = time.perf_counter() - t1
        serial_cpu_s = time.process_time() - cpu1
        print(f"serial: {serial_s:.1f} s ({serial_cpu_s:.1f} s CPU); {serial_failed} failed",
              flush=True)

        same = close = 0
        run_wall: dict[str, list[float]] = {"cluster": [], "serial": []}
        for spec in plan.runs:
            a = _read_summary(run_dir(cluster_dir, spec.case, spec.seed))
            b = _read_summary(run_dir(serial_dir, spec.case, spec.seed))
            if a is not None:
                run_wall["cluster"].append(float(a["wall_seconds"]))
            if b is not None:
                run_wall["serial"].append(float(b["wall_seconds"]))
            if a is not None and b is not None:
                same += _result_key(a) == _result_key(b)
                close += _close(_result_key(a), _result_key(b))

    rows = [
        ("local cluster, incl. start-up", cluster_total_s),
        ("local cluster, runs only", cluster_run_s),
        ("one process, in sequence", serial_s),
    ]
    print()
    print(f"{'mode':32s} {'wall s':>9s} {'s/run':>8s} {'speed-up':>9s}")
    for label, wall in rows:
        print(f"{label:32s} {wall:9.1f} {wall / n:8.2f} {serial_s / wall:8.2f}x")
    print(f"same results (cluster vs sequence): {same}/{n} bit for bit, {close}/{n} within "
          "1e-9 relative")
    mean_run = {k: (sum(v) / len(v) if v else math.nan) for k, v in run_wall.items()}
    print(f"mean wall time of one run: {mean_run['cluster']:.2f} s on a worker, "
          f"{mean_run['serial']:.2f} s in sequence")
    if args.json:
        doc = {
            "runs": n, "scenarios": args.scenarios, "seeds": args.seeds, "hours": hours,
            "workers": workers, "cores": os.cpu_count(), "python": platform.python_version(),
            "cluster_startup_s": startup_s, "cluster_runs_s": cluster_run_s,
            "cluster_total_s": cluster_total_s, "serial_s": serial_s,
            "speedup_incl_startup": serial_s / cluster_total_s,
            "speedup_runs_only": serial_s / cluster_run_s,
            "serial_cpu_s": serial_cpu_s, "mean_run_wall_cluster_s": mean_run["cluster"],
            "mean_run_wall_serial_s": mean_run["serial"],
            "identical_results": same, "close_results": close,
            "cluster_failed": len(outcome.failed),
            "serial_failed": serial_failed,
        }
        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
