"""`auvsampler sim`: run a mission in the fast simulator and write its run folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "sim"
HELP = "simulate a mission far faster than real time and write a run folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", nargs="?", default="default",
                        help="built-in scenario name (see `auvsampler scenarios`) or a mission "
                        "TOML file (default: default)")
    parser.add_argument("--data", metavar="FILE", help="SINMOD or CF z-level netCDF file "
                        "(default: the scenario's, normally the embedded field)")
    parser.add_argument("--hours", type=float, help="mission duration in hours")
    parser.add_argument("--seed", type=int, help="random seed (sensor noise, link losses)")
    parser.add_argument("--out", metavar="DIR", help="run folder (default: runs/SCENARIO-seedN, "
                        "with a number added if it exists)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _default_out(scenario: str, seed: int) -> Path:
    base = Path("runs") / f"{Path(scenario).stem}-seed{seed}"
    out, k = base, 2
    while out.exists() and any(out.iterdir()):
        out = base.with_name(f"{base.name}-{k}")
        k += 1
    return out


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from auvsampler.config import ConfigError
    from auvsampler.sim.engine import run_mission
    from auvsampler.sim.report import format_summary
    from auvsampler.sim.scenarios import load_scenario

    try:
        mission = load_scenario(args.scenario).with_overrides(
            data_file=args.data, duration_h=args.hours, seed=args.seed)
    except ConfigError as exc:
        print(f"auvsampler sim: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else _default_out(mission.name, mission.seed)
    bar = None
    if not args.no_progress:
        bar = tqdm(total=round(mission.duration_h, 2), unit="h", desc=f"sim {mission.name}",
                   file=sys.stderr, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} h "
                   "[{elapsed}<{remaining}]")

    def progress(t_s: float, end_s: float) -> None:
        if bar is not None:
            bar.update(round(t_s / 3600.0, 2) - bar.n)

    try:
        result = run_mission(mission, out, overwrite=args.overwrite, progress=progress)
    except (ConfigError, ValueError, OSError) as exc:
        print(f"auvsampler sim: {exc}", file=sys.stderr)
        return 2
    finally:
        if bar is not None:
            bar.close()
    print(format_summary(result.summary))
    print(f"run folder: {out}")
    return 0
