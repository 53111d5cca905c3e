"""`auvsampler report RUN_DIR`: one self-contained HTML page describing a run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "report"
HELP = "write a self-contained HTML report (config, summary, figures) of a run folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a mission's run folder")
    parser.add_argument("--out", type=Path, metavar="FILE",
                        help="the HTML file to write (default: RUN_DIR/report.html)")
    parser.add_argument("--dpi", type=int, default=100,
                        help="resolution of the inlined figures (default 100)")


def run(args: argparse.Namespace) -> int:
    from auvsampler.analysis.cli_support import open_run
    from auvsampler.analysis.report import write_report
    from auvsampler.analysis.runfolder import RunFolderError

    if args.dpi < 20 or args.dpi > 600:
        print(f"error: --dpi {args.dpi} is outside 20..600", file=sys.stderr)
        return 2
    try:
        run_folder = open_run(args.run_dir)
    except RunFolderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    out = args.out if args.out is not None else args.run_dir / "report.html"
    print(write_report(run_folder, out, dpi=args.dpi))
    return 0
