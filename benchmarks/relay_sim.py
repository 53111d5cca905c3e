"""Relay in the fast simulator: bytes and convergence of four vehicles with relay on and off.

    python benchmarks/relay_sim.py [--hours 6] [--periods 1 3 6] [--workers 1] [--json FILE]

The `fleet-of-four` scenario (four vehicles, one east-west strip each, 2.5 km apart; link loss
0.2, latency 2 s, 400 B/s) on three links: `full` (no range limit: every vehicle hears every
other), `chain` (3 km, the scenario's: only neighbours in range, all the time) and `partitions`
(2.5 km: neighbours in range about a fifth of the time for the outer pairs, most of it for the
middle pair, so the fleet splits and joins again). Each runs without relay and with relay after
each of `--periods` share periods. Prints per run: bytes sent per vehicle-hour, the time for a
cell to reach every vehicle (median, p90, max, and how many of the cells closed half an hour
before the end did), the onboard maps' MAE minus the combined map's (mean over hourly rows and
at the end) and the combined map's final MAE.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from fleet_figures import figures, load_simulated  # beside this script

from auvsampler.drive.simulated import run_mission
from auvsampler.mission.scenarios import load_scenario
from auvsampler.runs.layout import COMBINED_MODEL

LINKS = {"full": math.inf, "chain": 3000.0, "partitions": 2500.0}


def measure(link: str, periods: float | None, hours: float) -> dict[str, Any]:
    """One run of `fleet-of-four` on ``link`` (relay after ``periods``; None: no relay)."""
    mission = load_scenario("fleet-of-four").with_overrides(duration_h=hours)
    mission = mission.with_setting("communication.range_m", LINKS[link])
    mission = mission.with_setting("communication.relay", periods is not None)
    if periods is not None:
        mission = mission.with_setting("communication.relay_after_periods", periods)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_mission(mission, Path(tmp) / "run")
        wall = time.perf_counter() - t0
        fleet = load_simulated(Path(tmp) / "run")
    fig = figures(fleet)
    last = fig["mae"][-1]
    names = fleet.vehicles
    per_hour = fig["bytes_per_vehicle_hour"]
    return {"link": link, "relay_after_periods": periods, "wall_s": round(wall, 1),
            "bytes_per_vehicle_hour": round(sum(per_hour.values()) / len(per_hour)),
            **{f"spread_{k}": v for k, v in fig["spread"].items()},
            "gap_mean_c": fig["onboard_minus_combined_mae_mean"],
            "gap_final_c": sum(last[n] - last[COMBINED_MODEL] for n in names) / len(names),
            "combined_final_c": last[COMBINED_MODEL]}


def _row(r: dict[str, Any]) -> str:
    relay = "off" if r["relay_after_periods"] is None else f"{r['relay_after_periods']:g}"

    def s(key: str) -> str:
        v = r[f"spread_{key}"]
        return "never" if math.isinf(v) else f"{v:.0f}"

    return (f"{r['link']:11s}{relay:>6s}{r['bytes_per_vehicle_hour']:>11,d}"
            f"{s('median_s'):>8s}{s('p90_s'):>8s}{s('max_s'):>8s}"
            f"{r['spread_reached_all']:>6d}/{r['spread_cells']:<5d}"
            f"{1e3 * r['gap_mean_c']:9.3f}{1e3 * r['gap_final_c']:9.3f}"
            f"{1e3 * r['combined_final_c']:9.3f}{r['wall_s']:7.0f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=6.0, help="mission hours (default 6)")
    ap.add_argument("--periods", type=float, nargs="+", default=[1.0, 3.0, 6.0],
                    help="relay after these many share periods (default 1 3 6)")
    ap.add_argument("--links", nargs="+", default=list(LINKS), choices=list(LINKS))
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = ap.parse_args()
    jobs = [(link, p, args.hours) for link in args.links for p in [None, *args.periods]]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(measure, *zip(*jobs, strict=True)))
    print(f"fleet-of-four, {args.hours:g} h; spread: seconds from a cell's closing until every "
          "vehicle held it; gap: onboard MAE - combined MAE (1e-3 C), mean of the vehicles")
    print(f"{'link':11s}{'relay':>6s}{'B/veh-h':>11s}{'median':>8s}{'p90':>8s}{'max':>8s}"
          f"{'reached':>12s}{'gap mean':>9s}{'gap end':>9s}{'combined':>9s}{'wall':>7s}")
    for r in results:
        print(_row(r))
    print(f"{len(results)} runs in {time.perf_counter() - t0:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
