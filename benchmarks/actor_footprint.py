"""Footprint of `auvsampler run` beside a vehicle: resident memory and CPU of the actor process.

Starts an ocean server (`auvsampler oceanserver`), the built-in vehicle (`auvsampler
vehicle-sim`, real time unless --speed-factor) and one actor (`auvsampler run --place`) of a
mission (default: the default scenario, 50 x 50 cells, the learning GP and the sweep), each as
its own process, and reads the actor's /proc entry every --period-s for the whole mission
(--minutes of wall time, start-up included; --minutes x --speed-factor of vehicle time). With
--fleet every vehicle of the mission gets its vehicle and its actor, the actors sharing with one
another, so each model holds its peers' cells too. Prints, and with --json writes, the peak
resident set (`rss_mb_peak`, MB), the mean CPU over the run (`cpu_percent_mean`, % of one
core) and the 99th percentile of the per-second CPU (`cpu_percent_p99_per_second`): of the one
actor, or with --fleet the largest over the actors (each actor's under `per_vehicle`).
Linux only (/proc).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

PAGE_MB = os.sysconf("SC_PAGE_SIZE") / 1e6
TICKS_S = os.sysconf("SC_CLK_TCK")


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS_S  # utime + stime


def _rss_mb(pid: int) -> float:
    return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE_MB


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))
    return ordered[k]


class _Watched:
    """One actor's process and what has been read of it."""

    def __init__(self, proc: subprocess.Popen, t0: float) -> None:
        self.proc = proc
        self.cpu_s = 0.0
        self.rss_peak_mb = 0.0
        self.per_second: list[float] = []
        self.trace: list[tuple[float, float]] = []  # (wall s since the start, resident MB)
        self.t0 = t0
        self.last = (t0, 0.0)

    def read(self, now: float) -> None:
        try:
            cpu, rss = _cpu_s(self.proc.pid), _rss_mb(self.proc.pid)
        except (FileNotFoundError, ProcessLookupError, IndexError):
            return
        self.rss_peak_mb = max(self.rss_peak_mb, rss)
        self.trace.append((round(now - self.t0, 2), round(rss, 2)))
        if now - self.last[0] >= 1.0:
            self.per_second.append(100.0 * (cpu - self.last[1]) / (now - self.last[0]))
            self.last = (now, cpu)
        self.cpu_s = cpu


def measure(config: str, vehicles: list[str], minutes: float, speed_factor: float,
            period_s: float, out_dir: Path
            ) -> tuple[dict[str, Any], dict[str, list[tuple[float, float]]]]:
    """Run the processes and watch the actors until their missions end: the figures and,
    per actor, its resident set over the run (wall s from the first actor's start, MB)."""
    ocean_port = _free_port(socket.SOCK_STREAM)
    discovery = {v: _free_port(socket.SOCK_DGRAM) for v in vehicles}
    exe = [sys.executable, "-m", "auvsampler"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [subprocess.Popen([*exe, "oceanserver", "--port", str(ocean_port)], **quiet)]
    procs += [subprocess.Popen([*exe, "vehicle-sim", "--name", v, "--speed-factor",
                                str(speed_factor), "--announce-to", f"127.0.0.1:{discovery[v]}"],
                               **quiet) for v in vehicles]
    watched: dict[str, _Watched] = {}
    try:
        time.sleep(2.0)  # the server and the vehicles up before the actors look for them
        hours = minutes * speed_factor / 60.0
        t0 = time.monotonic()
        for v in vehicles:
            peers = [a for o in vehicles if o != v for a in ("--announce-to",
                                                             f"127.0.0.1:{discovery[o]}")]
            actor = subprocess.Popen(
                [*exe, "run", "--vehicle", v, "--config", config, "--ocean",
                 f"127.0.0.1:{ocean_port}", "--discovery-port", str(discovery[v]), *peers,
                 "--place", "--hours", f"{hours:.6f}", "--out", str(out_dir / v)], **quiet)
            procs.append(actor)
            watched[v] = _Watched(actor, t0)
        while any(w.proc.poll() is None for w in watched.values()):
            now = time.monotonic()
            for w in watched.values():
                w.read(now)
            time.sleep(period_s)
        wall = time.monotonic() - t0
        for v, w in watched.items():
            if w.proc.wait(30) != 0:
                raise RuntimeError(f"auvsampler run of {v} ended with code {w.proc.returncode}")
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
    per_vehicle = {}
    for v, w in watched.items():
        summary = json.loads((out_dir / v / "summary.json").read_text())["per_vehicle"][v]
        per_vehicle[v] = {
            "rss_mb_peak": round(w.rss_peak_mb, 1),
            "cpu_percent_mean": round(100.0 * w.cpu_s / max(wall, 1e-9), 2),
            "cpu_percent_p99_per_second": round(_percentile(w.per_second, 0.99), 1),
            "waypoints_reached": summary["waypoints_reached"],
            "samples": summary["samples"],
            "observations": summary["observations"],
            "peer_cells_received": summary["peer_cells_received"],
            "distance_km": round(summary["distance_m"] / 1e3, 2),
            "stop_reason": summary.get("stop_reason"),
        }
    worst = {k: max(f[k] for f in per_vehicle.values())
             for k in ("rss_mb_peak", "cpu_percent_mean", "cpu_percent_p99_per_second")}
    figures: dict[str, Any] = {
        "config": config, "vehicle": ",".join(vehicles), "speed_factor": speed_factor,
        "mission_minutes": minutes * speed_factor, "wall_s": round(wall, 1), **worst}
    if len(vehicles) == 1:
        figures.update({k: per_vehicle[vehicles[0]][k]
                        for k in ("waypoints_reached", "samples", "observations",
                                  "peer_cells_received")})
    else:
        figures["per_vehicle"] = per_vehicle
    return figures, {v: w.trace for v, w in watched.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="default", help="scenario name or mission TOML")
    ap.add_argument("--vehicle", default="lauv-simulator-1")
    ap.add_argument("--fleet", action="store_true",
                    help="every vehicle of the mission, sharing (instead of --vehicle alone)")
    ap.add_argument("--minutes", type=float, default=3.0, help="wall minutes of mission")
    ap.add_argument("--speed-factor", type=float, default=1.0,
                    help="vehicle-sim speed (mission minutes = minutes x this)")
    ap.add_argument("--period-s", type=float, default=0.2, help="sampling period of /proc")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    ap.add_argument("--trace", metavar="CSV",
                    help="write each actor's resident set over the run (vehicle, wall_s, rss_mb)")
    args = ap.parse_args()
    vehicles = [args.vehicle]
    if args.fleet:
        from auvsampler.mission.scenarios import load_scenario

        vehicles = [v.name for v in load_scenario(args.config).vehicles]
    with tempfile.TemporaryDirectory() as tmp:
        figures, traces = measure(args.config, vehicles, args.minutes, args.speed_factor,
                          args.period_s, Path(tmp))
    for key, value in figures.items():
        print(f"{key:28s} {value}")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    if args.trace:
        rows = ["vehicle,wall_s,rss_mb"] + [f"{v},{t},{mb}" for v, trace in traces.items()
                                            for t, mb in trace]
        Path(args.trace).write_text("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
