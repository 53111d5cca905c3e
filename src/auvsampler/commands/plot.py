"""`auvsampler plot RUN_DIR`: the post-mission figures (PNG) and, optionally, an animation."""

from __future__ import annotations

import argparse
from pathlib import Path

from auvsampler.commands._errors import RunError, UsageError
from auvsampler.commands._paths import input_dir, output_dir
from auvsampler.commands._types import int_range, positive_float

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
    parser.add_argument("--fps", type=positive_float, default=4.0,
                        help="animation frames per second, > 0 (default 4)")
    parser.add_argument("--dpi", type=int_range(20, 600), default=130,
                        help="figure resolution, 20..600 (default 130)")


def run(args: argparse.Namespace) -> int:
    import sys

    from auvsampler.analysis import (
        NothingToPlotError,
        animate_run,
        animation_model,
        check_format,
        open_run,
        save_figures,
    )

    if args.format is not None and not args.animate:
        raise UsageError("--format applies to --animate only; add --animate or drop --format")
    fmt = args.format or "gif"
    if args.animate:
        try:
            check_format(fmt)
        except ValueError as exc:
            raise UsageError(f"--format {fmt}: {exc}") from None
        except RuntimeError as exc:  # the format is fine, a tool is missing here
            raise RunError(f"--format {fmt}: {exc}") from None
    input_dir(args.run_dir, "RUN_DIR")
    out_dir = output_dir(args.out if args.out is not None else args.run_dir / "figures",
                         "--out" if args.out is not None else "RUN_DIR/figures")
    run_folder = open_run(args.run_dir)
    if args.animate:
        try:
            animation_model(run_folder)
        except NothingToPlotError as exc:
            raise UsageError(f"--animate: {exc}; plot without --animate") from None
    result = save_figures(run_folder, out_dir, dpi=args.dpi)
    for path in result.written.values():
        print(path)
    for name, reason in result.skipped.items():
        print(f"skipped {name}: {reason}", file=sys.stderr)
    if args.animate:
        try:
            path = animate_run(run_folder, out_dir / f"mission.{fmt}", fmt=fmt, fps=args.fps)
        except (NothingToPlotError, RuntimeError) as exc:
            raise RunError(f"animation: {exc}") from None
        print(path)
    return 0
