"""A lying CTD in the default mission: final MAE with and without quality control.

    python benchmarks/sensor_faults.py [--seeds 3] [--hours 13] [--spike-rate 0.01]
        [--spike-size-c 2] [--stuck-s 600] [--workers 2]

Each seed runs the default mission three times: clean (QC on), with the faults and QC, with
the faults and no QC. The faults (``[sensor] faults``, drawn from the seed): ``--spike-rate``
of the samples spiked by +-``--spike-size-c``, one stuck period of ``--stuck-s`` per vehicle at
a time drawn within the mission. Prints the final combined-map MAE of each, the ratio of the
QC run to the clean one, the samples QC flagged, and how many samples of the clean run failed.
"""

from __future__ import annotations

import argparse
import dataclasses
from concurrent.futures import ProcessPoolExecutor
from typing import Any


def run_one(job: tuple[int, str, float, dict[str, Any]]) -> dict[str, Any]:
    from auvsampler.drive.simulated import run_mission
    from auvsampler.mission.scenarios import load_scenario
    from auvsampler.mission.sensor_faults import SensorFaults

    seed, case, hours, faults = job
    mission = load_scenario("default")
    sensor = dataclasses.replace(mission.sensor, qc=case != "faults, no QC",
                                 faults=SensorFaults(**(faults if case != "clean" else {})))
    mission = dataclasses.replace(mission, seed=seed, duration_h=hours, sensor=sensor)
    s = run_mission(mission).summary
    qc: dict[str, int] = {}
    for v in s["per_vehicle"].values():
        for k, n in v.get("qc", {}).items():
            qc[k] = qc.get(k, 0) + n
    spiked = sum(v.get("sensor_faults", {}).get("spiked", 0) for v in s["per_vehicle"].values())
    stuck = sum(v.get("sensor_faults", {}).get("stuck", 0) for v in s["per_vehicle"].values())
    return {"seed": seed, "case": case, "mae": s["mae_final"], "qc": qc, "spiked": spiked,
            "stuck": stuck}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--hours", type=float, default=13.0)
    parser.add_argument("--spike-rate", type=float, default=0.01)
    parser.add_argument("--spike-size-c", type=float, default=2.0)
    parser.add_argument("--stuck-s", type=float, default=600.0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    faults = {"spike_rate": args.spike_rate, "spike_size_c": args.spike_size_c,
              "stuck_s": args.stuck_s}
    cases = ("clean", "faults + QC", "faults, no QC")
    jobs = [(seed, case, args.hours, faults) for seed in range(args.seeds) for case in cases]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run_one, jobs))
    by = {(r["seed"], r["case"]): r for r in results}
    print(f"default mission {args.hours:g} h; faults: {faults}")
    print(f"{'seed':>4} {'clean MAE':>10} {'QC MAE':>10} {'QC/clean':>9} {'no-QC MAE':>10} "
          f"{'spiked':>7} {'stuck':>6} {'QC fail':>8} {'suspect':>8} {'clean fails':>11}")
    for seed in range(args.seeds):
        c, q, n = (by[seed, case] for case in cases)
        print(f"{seed:>4} {c['mae']:>10.5f} {q['mae']:>10.5f} {q['mae'] / c['mae']:>9.3f} "
              f"{n['mae']:>10.5f} {q['spiked']:>7} {q['stuck']:>6} {q['qc'].get('fail', 0):>8} "
              f"{q['qc'].get('suspect', 0):>8} {c['qc'].get('fail', 0):>11}")


if __name__ == "__main__":
    main()
