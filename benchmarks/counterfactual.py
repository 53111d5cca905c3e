"""Does the path follow the water? One forecast, two truths, and each path flown over the other.

The forecast is a data file's steps but the last (``[data] prior_until``); the two truths are its
last step with the water moved ``--displace-km`` east in one and west in the other
(``[truth] displace_m``). A scenario is flown over each truth; then each run's waypoints are flown
again, as a pre-planned route, over the other truth. A path that adapts to what it measures
differs between the truths (few sampled cells in common), and each truth is mapped better by its
own path than by the other's.

    python3 benchmarks/counterfactual.py --scenario default --hours 6 --json cf.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

from auvsampler.drive.simulated import Simulation
from auvsampler.field_suite import last_step_error
from auvsampler.grid import Cell
from auvsampler.mission.config import MissionConfig
from auvsampler.mission.scenarios import load_scenario
from auvsampler.runs.reader import RunFolder


def truths(mission: MissionConfig, displace_m: float) -> dict[str, MissionConfig]:
    """The scenario over its file's last step moved east and moved west, the forecast being
    the steps before it."""
    return {side: last_step_error(mission, (sign * displace_m, 0.0))
            for side, sign in (("east", 1.0), ("west", -1.0))}


def waypoints(run: RunFolder) -> dict[str, list[Cell]]:
    """Each vehicle's waypoints in the order it was sent them."""
    out: dict[str, list[Cell]] = {}
    for d in run.decisions:
        if d.get("waypoint") is not None:
            out.setdefault(str(d["vehicle"]), []).append((int(d["waypoint"][0]),
                                                          int(d["waypoint"][1])))
    return out


def sampled_cells(run: RunFolder) -> set[tuple[int, int]]:
    """The cells the fleet measured itself."""
    cells = run.cells
    own = cells["holder"] == cells["vehicle"] if len(cells["holder"]) else []
    return {(int(x), int(y)) for x, y, keep in zip(cells["ix"], cells["iy"], own,
                                                    strict=True) if keep}


def fly(mission: MissionConfig, out: Path, routes: dict[str, list[Cell]] | None = None
        ) -> RunFolder:
    """Simulate ``mission`` (its vehicles flying ``routes`` instead of planning, if given)."""
    sim = Simulation(mission, out, overwrite=True)
    if routes is not None:
        sim.setup.vehicles = [replace(v, planner=None, route=tuple(routes.get(v.name, ())))
                              for v in sim.setup.vehicles]
    sim.run()
    return RunFolder.load(out)


def measure(scenario: str, hours: float, displace_m: float, work: Path) -> dict[str, Any]:
    mission = load_scenario(scenario).with_overrides(duration_h=hours)
    missions = truths(mission, displace_m)
    own = {side: fly(m, work / f"{side}-own") for side, m in missions.items()}
    cells = {side: sampled_cells(run) for side, run in own.items()}
    common = cells["east"] & cells["west"]
    shared = 0.5 * (len(common) / max(1, len(cells["east"]))
                    + len(common) / max(1, len(cells["west"])))
    other = {"east": "west", "west": "east"}
    crossed = {side: fly(m, work / f"{side}-by-{other[side]}-path",
                         waypoints(own[other[side]])) for side, m in missions.items()}
    doc: dict[str, Any] = {"scenario": scenario, "hours": hours, "displace_m": displace_m,
                           "cells_sampled": {s: len(c) for s, c in cells.items()},
                           "cells_in_common": len(common), "fraction_in_common": shared,
                           "truths": {}}
    for side in missions:
        mine, theirs = own[side].summary, crossed[side].summary
        doc["truths"][side] = {
            "mae_prior": mine["mae_prior"],
            "mae_final_own_path": mine["mae_final"],
            "mae_final_other_path": theirs["mae_final"],
            "mae_time_mean_own_path": mine["mae_time_mean"],
            "mae_time_mean_other_path": theirs["mae_time_mean"],
            "distance_m_own_path": mine["distance_m"],
            "distance_m_other_path": theirs["distance_m"],
        }
    doc["own_path_maps_better"] = all(t["mae_final_own_path"] < t["mae_final_other_path"]
                                      for t in doc["truths"].values())
    return doc


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", nargs="+", default=["default"],
                   help="scenarios (names or mission files) to measure (default: default)")
    p.add_argument("--hours", type=float, default=6.0, help="mission hours (default 6)")
    p.add_argument("--displace-km", type=float, default=1.5,
                   help="how far each truth's water is moved east and west (default 1.5 km)")
    p.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = p.parse_args(argv)
    docs = []
    with tempfile.TemporaryDirectory(prefix="auvsampler-cf-") as tmp:
        for k, scenario in enumerate(args.scenario):
            doc = measure(scenario, args.hours, args.displace_km * 1e3, Path(tmp) / str(k))
            docs.append(doc)
            print(f"{scenario}: {doc['fraction_in_common']:.0%} of the sampled cells in common "
                  f"({doc['cells_in_common']} of {doc['cells_sampled']['east']} east, "
                  f"{doc['cells_sampled']['west']} west)")
            for side, t in doc["truths"].items():
                print(f"  truth moved {side}: final MAE {t['mae_final_own_path'] * 1e3:.2f} "
                      f"(its own path) vs {t['mae_final_other_path'] * 1e3:.2f} (the other "
                      f"truth's path) 1e-3 C; time-mean {t['mae_time_mean_own_path'] * 1e3:.2f}"
                      f" vs {t['mae_time_mean_other_path'] * 1e3:.2f}; prior "
                      f"{t['mae_prior'] * 1e3:.2f}")
            print(f"  each truth mapped better by its own path: "
                  f"{'yes' if doc['own_path_maps_better'] else 'no'}")
    if args.json:
        Path(args.json).write_text(json.dumps(docs, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
