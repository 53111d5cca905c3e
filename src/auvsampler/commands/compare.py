"""`auvsampler compare RUN_DIR ...`: a table of several runs' results, and MAE over time."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from auvsampler.commands._paths import input_dir, output_file

NAME = "compare"
HELP = "compare run folders: a table of cells sampled, MAE, RMSE and hotspot error"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR",
                        help="run folders to compare")
    parser.add_argument("--plot", type=Path, metavar="FILE",
                        help="also write a figure of MAE against mission time (PNG, or another "
                        "type by its suffix: .pdf, .svg, ...; .png is added to a name without one)")
    parser.add_argument("--json", type=Path, metavar="FILE",
                        help="also write the table rows as JSON")


def _labels(paths: list[Path]) -> list[str]:
    """Folder names, with their parent's name when two runs share a name or the folder is a
    sweep's seed folder (``runs/<case>/seed-<k>``: the case names the run)."""
    from auvsampler.sweep import SEED_PREFIX

    names = [p.resolve().name for p in paths]
    out = []
    for p, n in zip(paths, names, strict=True):
        seed_folder = n.startswith(SEED_PREFIX) and n[len(SEED_PREFIX):].isdigit()
        with_parent = names.count(n) > 1 or seed_folder
        out.append(f"{p.resolve().parent.name}/{n}" if with_parent else n)
    return out


def _figure_types() -> set[str]:
    from matplotlib.backend_bases import FigureCanvasBase

    return {f".{ext}" for ext in FigureCanvasBase.get_supported_filetypes()}


def run(args: argparse.Namespace) -> int:
    from auvsampler.analysis import comparison_row, fig_compare, format_table, json_rows, open_run

    for path in args.run_dirs:
        input_dir(path, "RUN_DIR")
    plot = args.plot
    if plot is not None:
        if not plot.suffix and not plot.is_dir():
            plot = plot.with_name(plot.name + ".png")
        plot = output_file(plot, "--plot", "mae.png", suffixes=_figure_types())
    if args.json is not None:
        output_file(args.json, "--json", "compare.json")
    runs = [open_run(path) for path in args.run_dirs]
    labels = _labels(list(args.run_dirs))
    rows = [comparison_row(r, label) for r, label in zip(runs, labels, strict=True)]
    print(format_table(rows))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(json_rows(rows), indent=2, allow_nan=False) + "\n",
                             encoding="utf-8")
        print(f"wrote {args.json}", file=sys.stderr)
    if plot is not None:
        plot.parent.mkdir(parents=True, exist_ok=True)
        fig_compare(runs, labels).savefig(plot, dpi=130)
        print(f"wrote {plot}", file=sys.stderr)
    return 0
