"""Where the actor's resident memory goes: its libraries, its start-up and a mission's refits.

    python3 benchmarks/actor_memory.py [--config default] [--cells 768] [--json FILE]

Two parts, each in a fresh interpreter (Linux: /proc/self/status):

1. libraries: the resident set each of the actor's libraries adds, imported one after the other
   in this order (numpy, scipy.linalg, scipy.optimize with the scipy parts it pulls in, imcpy,
   then auvsampler's `run` with everything it imports; no netCDF library: the actor lays its
   mission out in a child process);
2. stages: `auvsampler run`'s own start-up without a vehicle (command line, allocator setting,
   mission laid out in its child process, runner and learning GP built on a worker thread, as
   the actor does), then ``--cells`` observations of the truth along north-south lines
   assimilated 8 at a time on that thread, the map's mean and sd read after each block as the
   metrics do. After each stage and each refit: VmRSS, and VmHWM since the stage before (the
   peak within it).

A 13 h default mission holds about 375 own cells per vehicle, 750 with its peer's; refits happen
at 24, 48, 96, ... cells. MB are 10^6 bytes, as in `actor_footprint.py`. Figures are printed,
never asserted.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

LIBRARIES = ("numpy", "scipy.linalg", "scipy.optimize", "imcpy", "auvsampler.commands.run")

LIBRARY_COSTS = """
import importlib, json, sys
from pathlib import Path

def rss_mb():
    line = [x for x in Path("/proc/self/status").read_text().splitlines() if x.startswith("VmRSS")]
    return int(line[0].split()[1]) * 1024 / 1e6  # kB are KiB

rows, last = [["python", rss_mb()]], rss_mb()
for name in sys.argv[1:]:
    importlib.import_module(name)
    if name == "auvsampler.commands.run":  # the command line registers every subcommand
        from auvsampler.cli import build_parser
        from auvsampler.actor.mission_actor import MissionActor  # noqa: F401
        build_parser()
    now = rss_mb()
    rows.append([name, now - last])
    last = now
rows.append(["total", last])
print(json.dumps(rows))
"""

STAGES = """
import asyncio, json, sys, tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

def status_mb():
    d = dict(x.split(":", 1) for x in Path("/proc/self/status").read_text().splitlines())
    return tuple(int(d[k].split()[0]) * 1024 / 1e6 for k in ("VmRSS", "VmHWM"))  # KiB

rows = []
def stage(name):
    rss, hwm = status_mb()
    rows.append([name, rss, hwm])
    Path("/proc/self/clear_refs").write_text("5")  # VmHWM starts again from VmRSS

config, n_cells = sys.argv[1], int(sys.argv[2])
stage("interpreter")
from auvsampler.cli import build_parser
from auvsampler.commands.run import _mission_and_out
from auvsampler.actor.mission_actor import MissionActor
from auvsampler.actor.memory import fix_mmap_threshold
from auvsampler.actor.settings import ActorSettings
from auvsampler.model import Observation
args = build_parser().parse_args(["run", "--vehicle", "lauv-simulator-1", "--config", config,
                                  "--out", str(Path(tempfile.mkdtemp()) / "run")])
stage("imports")
mission, out = _mission_and_out(args)
fix_mmap_threshold()
actor = MissionActor(ActorSettings(mission=mission, vehicle=args.vehicle, out_dir=out, lsf=False))
actor._load()
stage("mission opened")
worker = ThreadPoolExecutor(1)
worker.submit(actor._prepare, asyncio.new_event_loop()).result()
model, setup = actor.core.model, actor.setup
stage(f"runner and GP built ({getattr(model, 'backend', '?')})")
grid, truth = setup.grid, setup.fields.truth_c
line = [(ix, iy) for ix in range(grid.nx)
        for iy in (range(grid.ny) if ix % 2 == 0 else range(grid.ny - 1, -1, -1))
        if grid.ocean[ix, iy]]
cells = (line * (n_cells // len(line) + 1))[:n_cells]

def feed(start):
    block = [Observation(c, float(truth[c]), 1e-6, f"bench/{start + k}", float(start + k))
             for k, c in enumerate(cells[start:start + 8])]
    refits = len(getattr(model, "refits", []))
    model.assimilate(block)
    model.mean_grid(), model.sd_grid()
    return len(getattr(model, "refits", [])) != refits

for start in range(0, n_cells, 8):
    if worker.submit(feed, start).result():
        stage(f"refit at {model.refits[-1].n_observations} cells")
stage(f"{n_cells} cells held")
print(json.dumps(rows))
"""


def _run(code: str, *argv: str) -> list:
    done = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="default", help="scenario name or mission TOML")
    ap.add_argument("--cells", type=int, default=768, help="observations to assimilate")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = ap.parse_args()
    libraries = _run(LIBRARY_COSTS, *LIBRARIES)
    stages = _run(STAGES, args.config, str(args.cells))
    print("libraries, in import order          resident MB added")
    for name, mb in libraries:
        print(f"  {name:34s} {mb:8.1f}")
    print("stages                              VmRSS MB   peak within MB")
    for name, rss, hwm in stages:
        print(f"  {name:34s} {rss:8.1f} {hwm:10.1f}")
    print(f"peak {max(h for _, _, h in stages):.1f} MB")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"config": args.config, "cells": args.cells, "libraries_mb": libraries,
             "stages_mb": [{"stage": n, "rss": r, "peak": h} for n, r, h in stages]},
            indent=2) + "\n")


if __name__ == "__main__":
    main()
