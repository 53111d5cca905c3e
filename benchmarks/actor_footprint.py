"""Footprint of `auvsampler run` beside a vehicle: resident memory and CPU of the actor process.

Starts an ocean server (`auvsampler oceanserver`), the built-in vehicle (`auvsampler
vehicle-sim`, real time unless --speed-factor) and one actor (`auvsampler run --place`) of a
mission (default: the default scenario, 50 x 50 cells, the learning GP and the sweep), each as
its own process, and reads the actor's /proc entry every --period-s for the whole mission
(--minutes of vehicle time; start-up included). Prints, and with --json writes, the peak
resident set (`rss_mb_peak`, MB), the mean CPU over the run (`cpu_percent_mean`, % of one
core) and the 99th percentile of the per-second CPU (`cpu_percent_p99_per_second`).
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


def measure(config: str, vehicle: str, minutes: float, speed_factor: float, period_s: float,
            out_dir: Path) -> dict[str, float | int | str]:
    """Run the three processes and watch the actor until its mission ends."""
    ocean_port = _free_port(socket.SOCK_STREAM)
    discovery = _free_port(socket.SOCK_DGRAM)
    exe = [sys.executable, "-m", "auvsampler"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [
        subprocess.Popen([*exe, "oceanserver", "--port", str(ocean_port)], **quiet),
        subprocess.Popen([*exe, "vehicle-sim", "--name", vehicle, "--speed-factor",
                          str(speed_factor), "--announce-to", f"127.0.0.1:{discovery}"],
                         **quiet),
    ]
    try:
        time.sleep(2.0)  # the server and the vehicle up before the actor looks for them
        hours = minutes * speed_factor / 60.0
        actor = subprocess.Popen(
            [*exe, "run", "--vehicle", vehicle, "--config", config, "--ocean",
             f"127.0.0.1:{ocean_port}", "--discovery-port", str(discovery), "--place",
             "--hours", f"{hours:.6f}", "--out", str(out_dir)], **quiet)
        procs.append(actor)
        t0, cpu0 = time.monotonic(), 0.0
        rss_peak, per_second, last = 0.0, [], (t0, 0.0)
        while actor.poll() is None:
            try:
                cpu, rss = _cpu_s(actor.pid), _rss_mb(actor.pid)
            except (FileNotFoundError, ProcessLookupError, IndexError):
                break
            now = time.monotonic()
            rss_peak = max(rss_peak, rss)
            if now - last[0] >= 1.0:
                per_second.append(100.0 * (cpu - last[1]) / (now - last[0]))
                last = (now, cpu)
            cpu0 = cpu
            time.sleep(period_s)
        wall = time.monotonic() - t0
        if actor.wait(30) != 0:
            raise RuntimeError(f"auvsampler run ended with code {actor.returncode}")
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
    summary = json.loads((out_dir / "summary.json").read_text())
    return {
        "config": config, "vehicle": vehicle, "speed_factor": speed_factor,
        "mission_minutes": minutes * speed_factor, "wall_s": round(wall, 1),
        "rss_mb_peak": round(rss_peak, 1),
        "cpu_percent_mean": round(100.0 * cpu0 / max(wall, 1e-9), 2),
        "cpu_percent_p99_per_second": round(_percentile(per_second, 0.99), 1),
        "waypoints_reached": summary["per_vehicle"][vehicle]["waypoints_reached"],
        "samples": summary["per_vehicle"][vehicle]["samples"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="default", help="scenario name or mission TOML")
    ap.add_argument("--vehicle", default="lauv-simulator-1")
    ap.add_argument("--minutes", type=float, default=3.0, help="wall minutes of mission")
    ap.add_argument("--speed-factor", type=float, default=1.0,
                    help="vehicle-sim speed (mission minutes = minutes x this)")
    ap.add_argument("--period-s", type=float, default=0.2, help="sampling period of /proc")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        figures = measure(args.config, args.vehicle, args.minutes, args.speed_factor,
                          args.period_s, Path(tmp) / "run")
    for key, value in figures.items():
        print(f"{key:28s} {value}")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")


if __name__ == "__main__":
    main()
