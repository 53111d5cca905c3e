"""Fast-simulator figures: speed of the default mission and sampling quality over seeds.

    python benchmarks/sim.py [--seeds 10] [--noise-sd-c 0.005] [--workers 2] [--json FILE]

Prints three tables:
1. speed: wall time of the default 13-hour two-vehicle mission and its ratio to real time;
2. quality at equal distance per vehicle, over seeds (sensor noise and launch cells drawn per
   seed, as `auvsampler sweep` does): the default
   method against the thesis's best setup (Sim 6) and the lawnmower, final MAE and MAE averaged
   over mission time, mean with a 95 % interval, and the default's ratio to each;
3. the seed thesis's conclusion re-tested: two communicating vehicles, two without
   communication, one vehicle for the same total hours (final map MAE).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from scipy import stats

QUALITY = ("default", "thesis-sim06", "lawnmower")
COMMS = ("default", "no-comms", "one-vehicle")


def run_one(job: tuple[str, int, float, int]) -> dict[str, Any]:
    from auvsampler.drive.simulated import run_mission
    from auvsampler.sweep.plan import build_mission

    name, seed, noise, jitter = job
    mission = build_mission(name, seed, noise_sd_c=noise, start_jitter_cells=jitter)
    s = run_mission(mission).summary
    return {"scenario": name, "seed": seed, "mae_final": s["mae_final"],
            "mae_time_mean": s["mae_time_mean"], "rmse_final": s["rmse_final"],
            "mae_hotspot_final": s["mae_hotspot_final"], "wall_seconds": s["wall_seconds"],
            "sim_seconds": s["sim_seconds"], "distance_m": s["distance_m"],
            "vehicles": len(s["vehicles"])}


def interval(values: list[float]) -> tuple[float, float, float]:
    """Mean and the bounds of its 95 % Student-t interval."""
    v = np.asarray(values, float)
    mean = float(v.mean())
    if v.size < 2:
        return mean, mean, mean
    half = float(stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return mean, mean - half, mean + half


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--noise-sd-c", type=float, default=0.005,
                        help="sensor noise sd per sample, C (what varies between seeds)")
    parser.add_argument("--start-jitter-cells", type=int, default=2,
                        help="launch cells drawn per seed within this many cells (as sweeps do)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()

    t0 = time.perf_counter()
    speed = run_one(("default", 0, 0.0, 0))
    print("1. speed: default mission (2 vehicles, 13 h, 50 x 50 cells), one process")
    print(f"   wall {speed['wall_seconds']:.2f} s for {speed['sim_seconds'] / 3600:.0f} h "
          f"simulated = {speed['sim_seconds'] / speed['wall_seconds']:,.0f} x real time\n")

    names = sorted(set(QUALITY) | set(COMMS))
    jobs = [(n, s, args.noise_sd_c, args.start_jitter_cells)
            for n in names for s in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run_one, jobs))
    by = {n: [r for r in rows if r["scenario"] == n] for n in names}

    def agg(name: str, key: str) -> tuple[float, float, float]:
        return interval([r[key] for r in by[name]])

    result: dict[str, Any] = {
        "speed": {"wall_seconds": speed["wall_seconds"], "sim_seconds": speed["sim_seconds"],
                  "x_real_time": speed["sim_seconds"] / speed["wall_seconds"]},
        "seeds": args.seeds, "noise_sd_c": args.noise_sd_c,
        "start_jitter_cells": args.start_jitter_cells, "scenarios": {},
    }
    print(f"2. quality over {args.seeds} seeds (sensor noise sd {args.noise_sd_c} C, launch "
          f"cells within {args.start_jitter_cells} cells), MAE in 1e-3 C, mean [95 % interval]")
    print(f"   {'scenario':<14} {'km/vehicle':>10} {'final MAE':>24} {'time-mean MAE':>24}")
    for name in names:
        f, t = agg(name, "mae_final"), agg(name, "mae_time_mean")
        km = np.mean([r["distance_m"] / r["vehicles"] for r in by[name]]) / 1000
        result["scenarios"][name] = {
            "n": len(by[name]), "km_per_vehicle": km,
            "mae_final_mean": f[0], "mae_final_ci95": [f[1], f[2]],
            "mae_time_mean_mean": t[0], "mae_time_mean_ci95": [t[1], t[2]],
            "rmse_final_mean": agg(name, "rmse_final")[0],
            "mae_hotspot_final_mean": agg(name, "mae_hotspot_final")[0],
        }
        if name in QUALITY:
            print(f"   {name:<14} {km:>10.1f} {f[0] * 1e3:>8.2f} [{f[1] * 1e3:5.2f}, "
                  f"{f[2] * 1e3:5.2f}] {t[0] * 1e3:>8.2f} [{t[1] * 1e3:5.2f}, {t[2] * 1e3:5.2f}]")
    d = result["scenarios"]["default"]
    ratios = {}
    for other in ("thesis-sim06", "lawnmower"):
        o = result["scenarios"][other]
        ratios[other] = {
            "final": d["mae_final_mean"] / o["mae_final_mean"],
            "time_mean": d["mae_time_mean_mean"] / o["mae_time_mean_mean"],
        }
        print(f"   default / {other:<13} final {ratios[other]['final']:.2f}  "
              f"time-mean {ratios[other]['time_mean']:.2f}")
    result["ratios_default_to"] = ratios
    print("\n3. communication (final map MAE, 1e-3 C, mean [95 % interval])")
    for name, label in (("default", "two vehicles, communicating, 13 h"),
                        ("no-comms", "two vehicles, no communication, 13 h"),
                        ("one-vehicle", "one vehicle, 26 h")):
        f = agg(name, "mae_final")
        print(f"   {label:<38} {f[0] * 1e3:6.2f} [{f[1] * 1e3:5.2f}, {f[2] * 1e3:5.2f}]")
    result["total_wall_seconds"] = time.perf_counter() - t0
    print(f"\n{len(jobs) + 1} runs in {result['total_wall_seconds']:.0f} s")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=2)


if __name__ == "__main__":
    main()
