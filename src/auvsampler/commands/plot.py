"""`auvsampler plot RUN_DIR`: the post-mission figures (PNG) and, optionally, an animation."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "plot"
HELP = "draw the figures of a run folder as PNG files (and optionally an animation)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a mission's run folder")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="where to write the figures (default: RUN_DIR/figures)")
    parser.add_argument("--animate", action="store_true",
                        help="also write an animation of the mission from its GP snapshots")
    parser.add_argument("--format", choices=("gif", "mp4"), default=None,
                        help="animation format (default gif; mp4 needs ffmpeg)")
    parser.add_argument("--fps", type=float, default=4.0,
                        help="animation frames per second (default 4)")
    parser.add_argument("--dpi", type=int, default=130, help="figure resolution (default 130)")


def run(args: argparse.Namespace) -> int:
    from auvsampler.analysis.animate import animate_run, check_format
    from auvsampler.analysis.cli_support import open_run
    from auvsampler.analysis.plots import NothingToPlotError, save_figures
    from auvsampler.analysis.runfolder import RunFolderError

    if args.format is not None and not args.animate:
        print("error: --format applies to --animate only", file=sys.stderr)
        return 2
    if args.dpi < 20 or args.dpi > 600:
        print(f"error: --dpi {args.dpi} is outside 20..600", file=sys.stderr)
        return 2
    fmt = args.format or "gif"
    if args.animate:
        try:
            check_format(fmt)
        except (RuntimeError, ValueError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
    try:
        run_folder = open_run(args.run_dir)
    except RunFolderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    out_dir = args.out if args.out is not None else args.run_dir / "figures"
    result = save_figures(run_folder, out_dir, dpi=args.dpi)
    for path in result.written.values():
        print(path)
    for name, reason in result.skipped.items():
        print(f"skipped {name}: {reason}", file=sys.stderr)
    if args.animate:
        try:
            path = animate_run(run_folder, out_dir / f"mission.{fmt}", fmt=fmt, fps=args.fps)
        except (NothingToPlotError, RuntimeError, ValueError) as exc:
            print(f"error: animation: {exc}", file=sys.stderr)
            return 1
        print(path)
    return 0
