"""A fleet of four over IMC beside the same mission in the fast simulator.

    python benchmarks/fleet_imc.py [--config fleet-of-four] [--hours 3] [--speed-factor 20]
        [--lead-s 60] [--out DIR] [--own-network] [--json FILE]

Starts one ocean server (`auvsampler oceanserver`), four built-in vehicles (`auvsampler
vehicle-sim`, --speed-factor times real time, all on one clock: `--clock-anchor`) and four
actors (`auvsampler run --place`, without LSF logs, all beginning at one vehicle time,
--lead-s wall seconds after the start: `--start-at`), each as its own process on loopback, and
runs the mission (default `fleet-of-four`: four strips, a 3 km lossy link, so only neighbours
hear each other and cells reach the others by relay) for --hours of vehicle time. Then runs
the same mission in the fast simulator and reads both: bytes sent per vehicle per hour of
vehicle time, the time for a cell to reach every vehicle (median, p90, max; from each run
folder's ``cells.csv``: who holds which sample id since when), and each onboard map's MAE beside
the combined map's (for the actors rebuilt from the four folders' own cells, as the simulator
builds it). Also how well the actors kept up with the clock: samples taken against one a
second, samples the ocean server did not answer, plan restarts. Linux, loopback only; the
processes announce themselves on DUNE's discovery ports, so where other IMC systems run on the
machine, --own-network runs the whole fleet in a network namespace of its own (root, unshare(1)).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from fleet_figures import figures, load_actors, load_simulated, print_side_by_side

from auvsampler.drive.simulated import run_mission
from auvsampler.mission.scenarios import load_scenario, scenario_path
from auvsampler.runs.reader import RunFolder

INSIDE = "--inside-own-network"


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _udp() -> int:
    return _free_port(socket.SOCK_DGRAM)


def run_fleet(config: str, names: list[str], hours: float, speed_factor: float, lead_s: float,
              out: Path) -> float:
    """The ocean server, the vehicle-sims and the actors as processes, until every actor's
    mission is over (each begins ``lead_s`` wall seconds after the vehicles' clock origin);
    returns the wall seconds from the actors' start."""
    exe = [sys.executable, "-m", "auvsampler"]
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    ocean = _free_port(socket.SOCK_STREAM)
    sim_disc = {n: _udp() for n in names}
    actor_disc = {n: _udp() for n in names}
    origin = time.time()
    start_at = origin + speed_factor * lead_s
    procs: list[subprocess.Popen] = []

    def start(args: list[str], log: str) -> subprocess.Popen:
        with open(logs / log, "w") as f:
            p = subprocess.Popen([*exe, *args], stdout=f, stderr=subprocess.STDOUT)
        procs.append(p)
        return p

    try:
        start(["oceanserver", "--port", str(ocean)], "oceanserver.txt")
        for n in names:
            start(["vehicle-sim", "--name", n, "--speed-factor", str(speed_factor),
                   "--clock-anchor", repr(origin), "--port", str(_udp()),
                   "--discovery-port", str(sim_disc[n]),
                   "--announce-to", f"127.0.0.1:{actor_disc[n]}"], f"vehicle-sim-{n}.txt")
        time.sleep(3.0)  # the server and the vehicles up before the actors look for them
        t0 = time.monotonic()
        actors = []
        for n in names:
            peers = [a for p in names if p != n for a in ("--announce-to",
                                                          f"127.0.0.1:{actor_disc[p]}")]
            actors.append(start(
                ["run", "--vehicle", n, "--config", config, "--ocean", f"127.0.0.1:{ocean}",
                 "--discovery-port", str(actor_disc[n]), "--imc-port", str(_udp()),
                 "--start-at", repr(start_at),
                 "--announce-to", f"127.0.0.1:{sim_disc[n]}", *peers, "--place", "--no-lsf",
                 "--hours", f"{hours:.6f}", "--out", str(out / n)], f"actor-{n}.txt"))
        limit = lead_s + hours * 3600.0 / speed_factor * 1.5 + 300.0
        for n, a in zip(names, actors, strict=True):
            left = max(1.0, limit - (time.monotonic() - t0))
            if a.wait(left) != 0:
                raise RuntimeError(f"auvsampler run --vehicle {n} ended with code "
                                   f"{a.returncode}; see {logs}")
        return time.monotonic() - t0
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()


def keeping_up(out: Path, names: list[str]) -> dict[str, dict[str, Any]]:
    """Per actor: when it began (mission s: late when it was not ready at the fleet's start),
    samples against one a vehicle second, samples missing, plan restarts."""
    rows = {}
    for n in names:
        s = json.loads((out / n / "summary.json").read_text())
        pv = s["per_vehicle"][n]
        first = RunFolder.load(out / n).samples["time_s"]
        rows[n] = {"began_s": round(float(first.min()), 1) if len(first) else None,
                   "samples_per_second": round(pv["samples"] / max(s["sim_seconds"], 1.0), 3),
                   "ocean_samples_missing": s["ocean_samples_missing"],
                   "plan_restarts": pv["plan_restarts"], "distance_km": pv["distance_m"] / 1e3,
                   "wall_seconds": s["wall_seconds"]}
    return rows


def _own_network(argv: list[str]) -> None:
    """Run this script again in a new network namespace with its loopback up."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        sys.exit("fleet_imc: --own-network needs root and unshare(1)")
    os.execvp("unshare", ["unshare", "-n", "--", sys.executable, os.path.abspath(__file__),
                          INSIDE, *argv])


def main() -> None:
    argv = sys.argv[1:]
    if INSIDE in argv:
        argv.remove(INSIDE)
        subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    elif "--own-network" in argv:
        _own_network([a for a in argv if a != "--own-network"])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="fleet-of-four", help="scenario name or mission TOML "
                    "with four vehicles (default fleet-of-four)")
    ap.add_argument("--hours", type=float, default=3.0, help="hours of vehicle time (3)")
    ap.add_argument("--speed-factor", type=float, default=20.0,
                    help="vehicle-sim clock rate (default 20: 3 h in 9 min)")
    ap.add_argument("--lead-s", type=float, default=60.0,
                    help="wall seconds the actors have to start before the mission begins "
                         "(default 60)")
    ap.add_argument("--out", metavar="DIR", default="fleet-imc",
                    help="where the run folders go (default ./fleet-imc; must not exist)")
    ap.add_argument("--own-network", action="store_true",
                    help="run in a network namespace of its own (root, unshare(1))")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out.exists():
        ap.error(f"--out {out} exists; choose another")
    mission = load_scenario(args.config).with_overrides(duration_h=args.hours)
    names = [v.name for v in mission.vehicles]
    config = str(scenario_path(args.config)) if Path(args.config).suffix != ".toml" \
        else args.config
    wall = run_fleet(config, names, args.hours, args.speed_factor, args.lead_s, out)
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    cores = (usage.ru_utime + usage.ru_stime) / max(wall, 1e-9)
    t0 = time.perf_counter()
    run_mission(mission, out / "sim")
    sim_wall = time.perf_counter() - t0
    imc = figures(load_actors({n: out / n for n in names}))
    sim = figures(load_simulated(out / "sim"))
    kept = keeping_up(out, names)
    print(f"{mission.name}: {len(names)} vehicles, {args.hours:g} h of vehicle time; IMC at "
          f"{args.speed_factor:g} x real time took {wall:.0f} s of wall time (its nine "
          f"processes {cores:.2f} cores on average), the fast simulator {sim_wall:.0f} s")
    print_side_by_side({"imc": imc, "fast sim": sim}, names)
    print("the actors keeping up with the clock")
    for n, row in kept.items():
        print(f"  {n:22s}" + "  ".join(f"{k} {v}" for k, v in row.items()))
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"config": args.config, "hours": args.hours, "speed_factor": args.speed_factor,
             "wall_s": round(wall, 1), "fleet_cores_mean": round(cores, 2),
             "sim_wall_s": round(sim_wall, 1), "imc": imc,
             "fast_sim": sim, "keeping_up": kept}, indent=2, default=float) + "\n")


if __name__ == "__main__":
    main()
