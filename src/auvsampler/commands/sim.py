"""`auvsampler sim`: run a mission in the fast simulator and write its run folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from auvsampler.commands._errors import Interrupted, UsageError
from auvsampler.commands._paths import data_file, output_dir
from auvsampler.commands._types import non_negative_int, positive_float

NAME = "sim"
HELP = "simulate a mission far faster than real time and write a run folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", nargs="?", default="default",
                        help="built-in scenario name (see `auvsampler scenarios`) or a mission "
                        "TOML file (default: default)")
    parser.add_argument("--data", metavar="FILE", help="SINMOD or CF z-level netCDF file "
                        "(default: the scenario's, normally the embedded field)")
    parser.add_argument("--hours", type=positive_float, help="mission duration in hours")
    parser.add_argument("--seed", type=non_negative_int,
                        help="random seed, a whole number >= 0: it draws the sensor noise and "
                        "link losses, so it changes nothing in a mission without either")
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


def _says_stages(args: argparse.Namespace) -> bool:
    """Start-up stages are told on a terminal, with the progress bar."""
    return not args.no_progress and sys.stderr.isatty()


def run(args: argparse.Namespace) -> int:
    if _says_stages(args):  # the first word before the imports, within about a second
        print(f"sim {args.scenario}: reading the mission ...", file=sys.stderr, flush=True)
    from auvsampler.drive import run_mission
    from auvsampler.mission import format_summary, load_scenario, seed_matters

    if args.data is not None:
        data_file(args.data, "--data")
    mission = load_scenario(args.scenario).with_overrides(
        data_file=args.data, duration_h=args.hours, seed=args.seed)
    if args.data is None:
        data_file(mission.data_path(), f"{mission.source or mission.name}: data.file")
    if args.out:
        out = output_dir(args.out, "--out")
        if out.is_dir() and any(out.iterdir()) and not args.overwrite:
            raise UsageError(f"--out {args.out} is not empty; choose another --out, or add "
                             "--overwrite to replace the run in it")
    else:
        out = _default_out(mission.name, mission.seed)
    if args.seed is not None and not seed_matters(mission):
        print(f"note: {mission.name} has no sensor noise and no lossy link, so --seed "
              f"{args.seed} gives the same run as any other seed (set sensor.noise_sd_c or "
              "communication.loss_probability in a mission file, or use `auvsampler sweep`)",
              file=sys.stderr)
    bar = None
    shown_h = -1.0
    """The hours the bar last showed (it moves in steps of 0.01 h)."""

    def stage(what: str) -> None:
        if _says_stages(args):
            print(f"sim {mission.name}: {what} ...", file=sys.stderr, flush=True)

    def progress(t_s: float, end_s: float) -> None:
        nonlocal bar, shown_h
        hours = round(t_s / 3600.0, 2)
        if hours == shown_h:  # told at every event (~40 000 in 13 h): the bar moves less often
            return
        shown_h = hours
        if bar is None:  # the set-up is done: the mission's hours from here
            from tqdm import tqdm

            bar = tqdm(total=round(mission.duration_h, 2), unit="h", desc=f"sim {mission.name}",
                       file=sys.stderr, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} h "
                       "[{elapsed}<{remaining}]")
        bar.update(hours - bar.n)

    try:
        result = run_mission(mission, out, overwrite=args.overwrite,
                             progress=None if args.no_progress else progress, stage=stage)
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
            bar = None
        kept = (f"{out} holds the partial run (no summary.json); rerun with --out {out} "
                "--overwrite to replace it") if out.is_dir() else "nothing was written"
        raise Interrupted(f"stopped by Ctrl-C; {kept}") from None
    finally:
        if bar is not None:
            bar.close()
    print(format_summary(result.summary))
    print(f"run folder: {out}")
    return 0
