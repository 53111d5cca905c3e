"""`auvsampler report RUN_DIR`: one self-contained HTML page describing a run."""

from __future__ import annotations

import argparse
from pathlib import Path

from auvsampler.commands._paths import input_dir, output_file
from auvsampler.commands._types import int_range

NAME = "report"
HELP = "write a self-contained HTML report (config, summary, figures) of a run folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a mission's run folder")
    parser.add_argument("--out", type=Path, metavar="FILE",
                        help="the HTML file to write (default: RUN_DIR/report.html)")
    parser.add_argument("--dpi", type=int_range(20, 600), default=100,
                        help="resolution of the inlined figures, 20..600 (default 100)")


def run(args: argparse.Namespace) -> int:
    from auvsampler.analysis import open_run, write_report

    input_dir(args.run_dir, "RUN_DIR")
    if args.out is not None:
        out = output_file(args.out, "--out", "report.html")
    else:
        out = output_file(args.run_dir / "report.html", "RUN_DIR/report.html", "report.html")
    run_folder = open_run(args.run_dir)
    print(write_report(run_folder, out, dpi=args.dpi))
    return 0
