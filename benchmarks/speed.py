"""Speed and peak memory of the fast simulator's standard runs, each in a fresh process.

    python3 benchmarks/speed.py [--repeat 3] [--cases KEY ...] [--quality reduced|full|off]
                                [--src DIR ...] [--json FILE]

Every case is one ``auvsampler`` command run as a subprocess (``python -m auvsampler ...``);
its wall time is from the start of the process to its end, its CPU time is its user + system
time, and its peak is the largest resident set of the process (or of any process it started
and waited for, e.g. Dask workers), all from ``os.wait4``. With ``--repeat N`` each figure is
the median of N runs. The keys (seconds; ``<key>_mb`` the peak in MB, ``<key>_cpu_s`` the CPU
seconds):

- ``default_13h_s``: ``auvsampler sim`` (the default mission: 2 vehicles, 13 h, 2 500 cells);
- ``volume_13h_s``: ``auvsampler sim volume`` (six depth layers);
- ``cells_10000_13h_s``: the default mission on 100 x 100 cells of 100 m;
- ``cells_40000_4auv_13h_s``: ``fleet-of-four`` on 200 x 200 cells of 100 m (a 20 km square),
  its launch cells spread over the strips as in the scenario and moved to the nearest sea;
- ``quality_suite_s``: ``benchmarks/quality.py`` on the development suite: ``--quality full``
  is its full run (10 areas x 3 methods x 5 seeds, many minutes), ``reduced`` (the default)
  2 areas x 3 methods x 2 seeds of 4 h, ``off`` leaves it out (the key is then absent);
- ``startup_first_line_s``: from the start of ``auvsampler sim`` on a (pseudo-)terminal to its
  first line of output (the first start-up stage it names); the process is stopped there;
- ``startup_set_up_s``: from the start of ``auvsampler sim`` with its output to a pipe to its
  first output, the progress bar (the set-up done: the mission read, the grid laid out, the
  pre-mission estimate); stopped there.

``--src DIR ...`` measures the source trees given (each a checkout with ``src/auvsampler``,
whose own ``benchmarks/quality.py`` times the quality suite; the run alternates between them,
case by case and repeat by repeat, so that a busy machine slows them alike) and prints their
figures side by side; the JSON then holds one object per tree. Python's bytecode cache is
used as an installed package uses it (for a tree, in a cache folder of its own, filled by a
short untimed mission first). Nothing here asserts a time: the figures are printed.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
CASES = ("default_13h_s", "volume_13h_s", "cells_10000_13h_s", "cells_40000_4auv_13h_s",
         "quality_suite_s", "startup_first_line_s", "startup_set_up_s")
REDUCED_AREAS = 2
"""Areas of the reduced quality run (the first of the suite)."""


class Measured(dict):
    """wall_s, cpu_s and peak_mb of one run."""


def _wait(proc: subprocess.Popen, t0: float) -> Measured:
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    return Measured(wall_s=wall, cpu_s=usage.ru_utime + usage.ru_stime,
                    peak_mb=usage.ru_maxrss / 1024.0, exit=proc.returncode)


def _env(src: Path | None, cache: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # an installed package has its bytecode
    env["PYTHONPYCACHEPREFIX"] = str(cache)
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join(
            [str(src / "src"), str(src)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def run_command(argv: list[str], env: dict[str, str], log: Path) -> Measured:
    """Run ``argv`` to its end; its output goes to ``log``."""
    with open(log, "wb") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env)
        m = _wait(proc, t0)
    if m["exit"] != 0:
        tail = log.read_text(errors="replace").strip().splitlines()[-3:]
        raise RuntimeError(f"{' '.join(argv)} exited with {m['exit']}: {' / '.join(tail)}")
    return m


def _interruptible() -> None:
    """In the child: Ctrl-C as at a shell (a benchmark run in the background inherits SIGINT
    ignored, and the command would then run to its end)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def first_line(argv: list[str], env: dict[str, str], terminal: bool = True) -> Measured:
    """Time from the start of ``argv`` to its first output (stdout or stderr); then stopped.
    ``terminal``: its output goes to a pseudo-terminal, as at a shell (where ``sim`` names
    each start-up stage); otherwise to a pipe (where its first output is the progress bar,
    once the set-up is done)."""
    t0 = time.perf_counter()
    if terminal:
        import pty

        leader, follower = pty.openpty()
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=follower,
                                stderr=follower, env=env, preexec_fn=_interruptible)
        os.close(follower)
        try:
            got = os.read(leader, 1)
        except OSError:  # the process ended without a byte
            got = b""
    else:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
                                preexec_fn=_interruptible)
        assert proc.stdout is not None
        got = proc.stdout.read(1)
    at = time.perf_counter() - t0
    proc.send_signal(signal.SIGINT)
    if terminal:
        while True:  # drain what it prints while it stops
            try:
                if not os.read(leader, 4096):
                    break
            except OSError:
                break
        os.close(leader)
    else:
        assert proc.stdout is not None
        proc.stdout.read()
    m = _wait(proc, t0)
    if not got:
        raise RuntimeError(f"{' '.join(argv)} printed nothing (exit {m['exit']})")
    m["wall_s"] = at
    return m


def _large_mission(scenario: str, side: int, cell_m: float, path: Path, python: str,
                   env: dict[str, str]) -> Path:
    """A mission file: ``scenario`` on ``side`` x ``side`` cells of ``cell_m``, its launch cells
    scaled to the grid and moved to the nearest sea (written by the measured tree's code)."""
    code = f"""
import copy
from auvsampler.field_suite import nearest_sea_cell
from auvsampler.mission.assembly import open_mission
from auvsampler.mission.config import mission_to_toml
from auvsampler.mission.config_parse import mission_from_dict
from auvsampler.mission.mission_fields import mission_grid
from auvsampler.mission.scenarios import load_scenario
from oceanserver import open_field

m = load_scenario({scenario!r})
old = m.grid.ny
for key, value in (("grid.nx", {side}), ("grid.ny", {side}), ("grid.cell_size_m", {cell_m})):
    m = m.with_setting(key, value)
field = open_field(m.data_path())
try:
    grid = mission_grid(field, m.grid.nx, m.grid.ny, m.grid.cell_size_m,
                        m.grid.centre_latlon_deg, m.grid.depth_m)
finally:
    field.close()
raw = copy.deepcopy(m.raw)
raw.update(name={path.stem!r}, seed=m.seed, duration_h=m.duration_h)
raw.setdefault("data", {{}})["file"] = m.data.file
for vehicle in raw["vehicles"]:
    ix, iy = vehicle["start_cell"]
    vehicle["start_cell"] = list(nearest_sea_cell(
        grid, (round(ix * {side} / old), round(iy * {side} / old))))
m = mission_from_dict(raw, source=m.source, base_dir=m.base_dir)
open_mission(m)
open({str(path)!r}, "w").write(mission_to_toml(m))
"""
    subprocess.run([python, "-c", code], env=env, check=True)
    return path


def case_commands(work: Path, python: str, env: dict[str, str], quality: str,
                  tree: Path | None = None) -> dict[str, tuple[str, Callable[[], Measured]]]:
    """Each case's command line (as printed) and how to measure it (``tree``: the checkout
    measured, whose own quality benchmark runs; None: this one's)."""
    sim = [python, "-m", "auvsampler", "sim", "--no-progress", "--overwrite"]
    out = work / "runs"
    cases: dict[str, list[str]] = {
        "default_13h_s": sim + ["--out", str(out / "default")],
        "volume_13h_s": sim + ["volume", "--out", str(out / "volume")],
    }
    missions = {"cells_10000_13h_s": ("default", 100, 100.0, "cells-10000"),
                "cells_40000_4auv_13h_s": ("fleet-of-four", 200, 100.0, "cells-40000-4auv")}
    made: dict[str, Path] = {}

    def mission_file(key: str) -> Path:
        if key not in made:
            scenario, side, cell_m, stem = missions[key]
            made[key] = _large_mission(scenario, side, cell_m, work / f"{stem}.toml", python,
                                       env)
        return made[key]

    for key, (_, _, _, stem) in missions.items():
        cases[key] = sim + [str(work / f"{stem}.toml"), "--out", str(out / stem)]
    if quality != "off":
        script = (tree or REPO) / "benchmarks" / "quality.py"
        q = [python, str(script if script.exists() else REPO / "benchmarks" / "quality.py"),
             "--fields", "suite",
             "--no-progress", "--workers", "2", "--json", str(work / "quality.json"),
             "--out", str(work / "quality-runs")]
        if quality == "reduced":
            from auvsampler.field_suite import SUITE_AREAS
            q += ["--seeds", "2", "--hours", "4", "--areas",
                  *[a.name for a in SUITE_AREAS[:REDUCED_AREAS]]]
        cases["quality_suite_s"] = q
    cases["startup_first_line_s"] = [python, "-m", "auvsampler", "sim", "--overwrite", "--out",
                                     str(out / "startup")]
    cases["startup_set_up_s"] = cases["startup_first_line_s"]
    log = work / "last.log"

    def measure(key: str, argv: list[str]) -> Callable[[], Measured]:
        def go() -> Measured:
            if key in missions:
                mission_file(key)
            if key == "quality_suite_s":  # a rerun would read the finished runs back
                subprocess.run(["rm", "-rf", str(work / "quality-runs")], check=True)
            if key in ("startup_first_line_s", "startup_set_up_s"):
                return first_line(argv, env, terminal=key == "startup_first_line_s")
            return run_command(argv, env, log)
        return go

    return {key: (" ".join(argv), measure(key, argv)) for key, argv in cases.items()}


def summarise(runs: list[Measured]) -> dict[str, float]:
    return {"s": statistics.median(r["wall_s"] for r in runs),
            "cpu_s": statistics.median(r["cpu_s"] for r in runs),
            "mb": statistics.median(r["peak_mb"] for r in runs),
            "runs": len(runs)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per case (median)")
    parser.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES),
                        metavar="KEY", help=f"the cases to run (default all: {', '.join(CASES)})")
    parser.add_argument("--quality", choices=("reduced", "full", "off"), default="reduced",
                        help="the quality suite's size (default reduced, see above)")
    parser.add_argument("--src", nargs="+", type=Path, metavar="DIR",
                        help="source trees to measure alternately (default: the installed one)")
    parser.add_argument("--work", type=Path, help="folder for runs (default: a temporary one)")
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    srcs: list[Path | None] = [None] if not args.src else [p.resolve() for p in args.src]
    for src in srcs:
        if src is not None and not (src / "src" / "auvsampler").is_dir():
            parser.error(f"--src {src}: no src/auvsampler in it")
    cases = [c for c in args.cases if c != "quality_suite_s" or args.quality != "off"]
    python = sys.executable
    with tempfile.TemporaryDirectory(prefix="auvsampler-speed-") as tmp:
        root = args.work.resolve() if args.work else Path(tmp)
        plans = []
        for k, src in enumerate(srcs):
            work = root / f"tree{k}"
            work.mkdir(parents=True, exist_ok=True)
            env = _env(src, root / f"pycache{k}")
            # a short mission first, untimed: the bytecode cache is then as an installed
            # package's, for the start-up as for every other case
            run_command([python, "-m", "auvsampler", "sim", "--hours", "0.05", "--no-progress",
                         "--overwrite", "--out", str(work / "runs" / "warm-up")], env,
                        work / "last.log")
            plans.append(case_commands(work, python, env, args.quality, src))
        results: list[dict[str, list[Measured]]] = [{c: [] for c in cases} for _ in srcs]
        for key in cases:
            print(f"{key}: {plans[0][key][0]}", flush=True)
            for rep in range(args.repeat):
                for k, src in enumerate(srcs):
                    m = plans[k][key][1]()
                    results[k][key].append(m)
                    name = "installed" if src is None else str(src)
                    print(f"  run {rep + 1} {name}: {m['wall_s']:.2f} s wall, "
                          f"{m['cpu_s']:.2f} s cpu, {m['peak_mb']:.0f} MB", flush=True)
        figures = []
        for k in range(len(srcs)):
            out: dict[str, Any] = {}
            for key in cases:
                s = summarise(results[k][key])
                out[key] = round(s["s"], 3)
                out[f"{key}_mb"] = round(s["mb"], 1)
                out[f"{key}_cpu_s"] = round(s["cpu_s"], 3)
            out["repeat"] = args.repeat
            out["quality"] = args.quality
            out["commands"] = {key: plans[k][key][0] for key in cases}
            if srcs[k] is not None:
                out["src"] = str(srcs[k])
            figures.append(out)
    names = ["installed" if s is None else s.name or str(s) for s in srcs]
    print(f"\nmedians of {args.repeat} (wall s / cpu s / peak MB):")
    print(f"{'case':26s}" + "".join(f"{n[:28]:>30s}" for n in names))
    for key in cases:
        row = "".join(f"{f[key]:>10.2f} {f[key + '_cpu_s']:>8.2f} {f[key + '_mb']:>9.0f}"
                      for f in figures)
        print(f"{key:26s}{row}")
    if args.quality == "reduced" and "quality_suite_s" in cases:
        print(f"(quality_suite_s: reduced, {REDUCED_AREAS} areas x 3 methods x 2 seeds of 4 h)")
    if args.json:
        data = figures[0] if len(figures) == 1 else {"trees": figures}
        Path(args.json).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    try:
        main()
    except (RuntimeError, subprocess.CalledProcessError) as exc:
        sys.exit(f"speed: {exc}")
