"""Ocean server throughput: round trips, batch points per second, in-process reader speed.

Starts ``python -m oceanserver --port 0`` in a subprocess (loopback), measures, stops it:

    python3 benchmarks/ocean_server.py [--requests 3000] [--clients 8] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

# This file is named like the package it measures: keep its folder off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from auvsampler import default_data_file  # noqa: E402
from oceanserver import OceanField, open_field  # noqa: E402

LINE_REQUEST = b"temperature lat=63.47 lon=7.52 date=20160114 time=0130 depth=0.5\n"
JSON_REQUEST = (b'{"id": 1, "vars": ["temperature"], "points": [{"lat": 63.47, "lon": 7.52, '
                b'"depth": 0.5, "time": "2016-01-14T01:30:00Z"}]}\n')


def start_server(data: str) -> tuple[subprocess.Popen, int]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    root = Path(__file__).resolve().parents[1]
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-m", "oceanserver", "--port", "0", "--data", data],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            env=env)
    deadline = time.monotonic() + 60
    assert proc.stderr is not None
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        if "listening on" in line:
            threading.Thread(target=proc.stderr.read, daemon=True).start()
            return proc, int(line.rsplit(":", 1)[1])
    proc.kill()
    raise RuntimeError("the ocean server did not start")


def round_trips(port: int, request: bytes, n: int) -> float:
    """Sequential requests per second on one connection."""
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        f = s.makefile("rb")
        for _ in range(50):  # warm-up
            s.sendall(request)
            f.readline()
        t0 = time.perf_counter()
        for _ in range(n):
            s.sendall(request)
            if not f.readline():
                raise RuntimeError("connection closed")
        return n / (time.perf_counter() - t0)


def concurrent_round_trips(port: int, request: bytes, n_each: int, clients: int) -> float:
    """Total requests per second of several clients sending sequentially at once."""
    barrier = threading.Barrier(clients + 1)
    done = []

    def client() -> None:
        with socket.create_connection(("127.0.0.1", port)) as s:
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            f = s.makefile("rb")
            barrier.wait()
            for _ in range(n_each):
                s.sendall(request)
                f.readline()
            done.append(time.perf_counter())

    threads = [threading.Thread(target=client) for _ in range(clients)]
    for t in threads:
        t.start()
    barrier.wait()
    t0 = time.perf_counter()
    for t in threads:
        t.join()
    return clients * n_each / (max(done) - t0)


def batch_points(port: int, field: OceanField, n_points: int, repeats: int) -> float:
    """Points per second in JSON requests of ``n_points`` points each."""
    rng = np.random.default_rng(0)
    lat, lon = field.grid_position_latlon_deg(rng.uniform(0, field.nx - 1, n_points),
                                              rng.uniform(0, field.ny - 1, n_points))
    tt = rng.uniform(field.time_posix_s[0], field.time_posix_s[-1], n_points)
    pts = [{"lat": a, "lon": b, "depth": 0.5, "time": t}
           for a, b, t in zip(lat.tolist(), lon.tolist(), tt.tolist(), strict=True)]
    req = (json.dumps({"id": 1, "vars": ["temperature"], "points": pts}) + "\n").encode()
    with socket.create_connection(("127.0.0.1", port)) as s:
        f = s.makefile("rb")
        s.sendall(req)
        f.readline()
        t0 = time.perf_counter()
        for _ in range(repeats):
            s.sendall(req)
            reply = f.readline()
        elapsed = time.perf_counter() - t0
    assert json.loads(reply)["status"], "bad reply"
    return n_points * repeats / elapsed


def reader_points(field: OceanField, n_points: int, repeats: int) -> float:
    """In-process OceanField.sample points per second (temperature, random 4-D points)."""
    rng = np.random.default_rng(1)
    lat, lon = field.grid_position_latlon_deg(rng.uniform(0, field.nx - 1, n_points),
                                              rng.uniform(0, field.ny - 1, n_points))
    depth = rng.uniform(0, 50, n_points)
    tt = rng.uniform(field.time_posix_s[0], field.time_posix_s[-1], n_points)
    field.sample(["temperature"], lat, lon, depth, tt)
    t0 = time.perf_counter()
    for _ in range(repeats):
        field.sample(["temperature"], lat, lon, depth, tt)
    return n_points * repeats / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(default_data_file()))
    parser.add_argument("--requests", type=int, default=3000)
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--batch-points", type=int, default=10_000)
    parser.add_argument("--batch-repeats", type=int, default=10)
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = parser.parse_args(argv)

    field = open_field(args.data)
    proc, port = start_server(args.data)
    try:
        res = {
            "requests_per_s": round_trips(port, LINE_REQUEST, args.requests),
            "json_requests_per_s": round_trips(port, JSON_REQUEST, args.requests),
            "concurrent_requests_per_s": concurrent_round_trips(
                port, LINE_REQUEST, max(1, args.requests // args.clients), args.clients),
            "batch_points_per_s": batch_points(port, field, args.batch_points,
                                               args.batch_repeats),
        }
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    res["reader_points_per_s"] = reader_points(field, 100_000, 5)
    res["reader_single_point_calls_per_s"] = 1.0 / (min(
        _timeit(lambda: field.sample(["temperature"], 63.47, 7.52, 0.5, 1452735000.0))
        for _ in range(3)))
    res.update({"clients": args.clients, "batch_points": args.batch_points, "cpus": os.cpu_count()})

    rows = [
        ("line protocol, 1 client, sequential", res["requests_per_s"], "requests/s"),
        ("JSON, 1 point, 1 client, sequential", res["json_requests_per_s"], "requests/s"),
        (f"line protocol, {args.clients} clients at once", res["concurrent_requests_per_s"],
         "requests/s"),
        (f"JSON batches of {args.batch_points} points", res["batch_points_per_s"], "points/s"),
        ("in-process reader, batch of 100000", res["reader_points_per_s"], "points/s"),
        ("in-process reader, single-point calls", res["reader_single_point_calls_per_s"],
         "calls/s"),
    ]
    print(f"{'measurement':44s} {'rate':>12s}  unit")
    for label, value, unit in rows:
        print(f"{label:44s} {value:12,.0f}  {unit}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
    return 0


def _timeit(fn, n: int = 2000) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


if __name__ == "__main__":
    sys.exit(main())
