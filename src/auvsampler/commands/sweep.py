"""`auvsampler sweep`: replicate runs of scenarios on Dask, with 95 % intervals over seeds."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from auvsampler.commands._errors import Interrupted, RunError, UsageError
from auvsampler.commands._paths import data_file, input_dir, output_dir
from auvsampler.commands._types import (
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
)

if TYPE_CHECKING:
    from auvsampler.sweep import SweepPlan

NAME = "sweep"
HELP = ("run scenarios x seeds x variations on a Dask cluster and summarise them with "
        "95 % intervals")


USAGE = """%(prog)s (SCENARIO ... | --thesis) --out DIR [--seeds N]
                        [--vary KEY=V1,V2 ...] [--set KEY=VALUE ...] [--hours H]
                        [--data FILE] [--noise-sd-c X] [--start-jitter-cells R]
                        [--scheduler ADDRESS] [--workers N] [--no-samples]
                        [--rerun-changed] [--no-progress] [--debug]
       %(prog)s --aggregate-only DIR"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from auvsampler.sweep import DEFAULT_NOISE_SD_C, DEFAULT_START_JITTER_CELLS

    parser.usage = USAGE  # --out is required unless --aggregate-only, which argparse cannot say

    parser.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                        help="built-in scenario names or mission TOML files")
    parser.add_argument("--thesis", action="store_true",
                        help="the seed thesis's study: default, its 12 scenarios and the baselines")
    parser.add_argument("--seeds", type=positive_int, default=10, metavar="N",
                        help="replicates per case: seeds 0..N-1 (default: 10)")
    parser.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2",
                        help="run every value of a mission-file key (TOML scalars), e.g. "
                        "planner.objective=variance_reduction,max_temperature; repeat for a "
                        "grid of combinations")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="set a mission-file key for every run, e.g. grid.nx=30")
    parser.add_argument("--hours", type=positive_float, metavar="H",
                        help="mission duration in hours (default: each scenario's)")
    parser.add_argument("--data", metavar="FILE",
                        help="SINMOD or CF z-level netCDF file for every run")
    parser.add_argument("--noise-sd-c", type=non_negative_float, metavar="X",
                        help="sensor noise sd in C for every run (0: none; default: "
                        f"{DEFAULT_NOISE_SD_C} where a scenario has none, else the scenario's)")
    parser.add_argument("--start-jitter-cells", type=non_negative_int,
                        default=DEFAULT_START_JITTER_CELLS,
                        metavar="R", help="move each launch cell by a seeded offset of up to R "
                        f"cells in x and y (0: the scenario's cells; default: "
                        f"{DEFAULT_START_JITTER_CELLS})")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="use a running Dask scheduler, e.g. tcp://127.0.0.1:8786 "
                        "(default: a local cluster)")
    parser.add_argument("--workers", type=positive_int, metavar="N",
                        help="worker processes of the local cluster (default: the number of cores)")
    parser.add_argument("--out", metavar="DIR",
                        help="sweep folder (runs resume in it); required unless --aggregate-only")
    parser.add_argument("--no-samples", action="store_true",
                        help="write each run folder without its raw samples (samples.csv and "
                             "samples.nc, about 60 %% of a 13 h run's folder); its tables, map "
                             "and the figures drawn from them stay")
    parser.add_argument("--rerun-changed", action="store_true",
                        help="rerun finished runs whose settings differ from this sweep's")
    parser.add_argument("--aggregate-only", metavar="DIR",
                        help="summarise an existing sweep folder without running anything")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def summarise(out_dir: Path, only: list[tuple[str, int]] | None = None) -> int:
    """Print the table and write aggregate.json and the figure; returns the number of runs."""
    from auvsampler.sweep import (
        FIGURE_FILE,
        aggregate_dir,
        format_table,
        plot_mae_over_time,
        write_aggregate,
    )

    try:
        table, records, unfinished = aggregate_dir(out_dir, only)
    except FileNotFoundError:  # no run has written its folder yet
        table, records, unfinished = {}, [], []
    if not records:
        print(f"no finished runs in {out_dir}")
        return 0
    print(format_table(table))
    print(f"aggregate: {write_aggregate(out_dir, table)}")
    try:
        print(f"figure: {plot_mae_over_time(records, out_dir / FIGURE_FILE, order=list(table))}")
    except ValueError as exc:
        print(f"no figure: {exc}")
    if unfinished:
        print(f"{len(unfinished)} run folder(s) without a summary (rerun the sweep to finish "
              f"them), e.g. {unfinished[0]}")
    return len(records)


def _deterministic_cases(plan: SweepPlan) -> list[str]:
    """Cases with nothing random in them (their seeds would all give the same run)."""
    from auvsampler.mission import seed_matters

    cases: list[str] = []
    seen: set[str] = set()
    for spec in plan.runs:
        if spec.case in seen:
            continue
        seen.add(spec.case)
        if not seed_matters(spec.mission):
            cases.append(spec.case)
    return cases


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """Treat SIGTERM like Ctrl-C while runs are under way, so the cluster is shut down cleanly."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _note_thesis_and_names(study: list[str], names: list[str]) -> None:
    """Say what ``--thesis`` with scenario names runs: the study and the names not in it."""
    extra = [n for n in names if n not in study]
    within = [n for n in names if n in study]
    parts = [f"note: --thesis runs {len(study)} scenarios (default, the thesis's and the "
             "baselines)"]
    if extra:
        parts.append(f"; also {', '.join(extra)}")
    if within:
        parts.append(f"; {', '.join(within)} {'is' if len(within) == 1 else 'are'} already "
                     "among them")
    print("".join(parts), file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    from auvsampler.mission import BASELINES, THESIS
    from auvsampler.sweep import (
        build_plan,
        execute_runs,
        open_client,
        parse_set,
        parse_vary,
        survey,
        write_manifest,
    )

    if args.aggregate_only:
        if args.scenarios or args.thesis:
            raise UsageError("--aggregate-only takes a sweep folder and no scenarios")
        folder = input_dir(args.aggregate_only, "--aggregate-only", "a sweep folder")
        if not (folder / "runs").is_dir():
            raise UsageError(f"--aggregate-only {args.aggregate_only} is not a sweep folder "
                             "(it has no runs/ folder); give the --out folder of a sweep")
        n = summarise(folder)
        return 0 if n else 1
    scenarios = list(args.scenarios)
    if args.thesis:
        study = list(dict.fromkeys(["default", *THESIS, *BASELINES]))
        if scenarios:
            _note_thesis_and_names(study, scenarios)
        scenarios = list(dict.fromkeys([*study, *scenarios]))
    if not scenarios:
        raise UsageError("name at least one scenario, or --thesis, or --aggregate-only DIR")
    if not args.out:
        raise UsageError("--out DIR is required: the sweep folder (runs resume in it)")
    output_dir(args.out, "--out")
    if args.data is not None:
        data_file(args.data, "--data")
    plan = build_plan(
        scenarios, args.seeds, args.out,
        vary=[parse_vary(v) for v in args.vary], fixed=[parse_set(s) for s in args.set],
        hours=args.hours, data_file=args.data, noise_sd_c=args.noise_sd_c,
        start_jitter_cells=args.start_jitter_cells, raw_samples=not args.no_samples,
    )
    if args.data is None:  # every scenario's own file, checked before a cluster starts
        for path, spec in {s.mission.data_path(): s for s in plan.runs}.items():
            data_file(path, f"{spec.mission.source or spec.case}: data.file")
    if args.seeds > 1 and args.start_jitter_cells == 0:
        same = _deterministic_cases(plan)
        if same:
            print("note: no sensor noise, lossy link or launch jitter in "
                  f"{', '.join(same[:4])}{' ...' if len(same) > 4 else ''}: "
                  "their seeds will give identical runs", file=sys.stderr)
    state = survey(plan, rerun_changed=args.rerun_changed)
    if state.changed and not args.rerun_changed:
        spec, diffs = state.changed[0]
        raise UsageError(
            f"{len(state.changed)} finished run(s) in {plan.out_dir} were made with other "
            f"settings, e.g. {spec.run_dir} ({'; '.join(diffs)}); use another --out, or "
            "--rerun-changed to replace them")
    print(f"sweep: {len(plan.cases)} case(s) x {len(plan.seeds)} seed(s) = {len(plan.runs)} "
          f"runs; {len(state.finished)} already finished, {len(state.todo)} to run"
          + (f" ({len(state.incomplete)} incomplete, rerun)" if state.incomplete else ""))
    try:
        write_manifest(plan)
    except OSError as exc:
        raise RunError(f"cannot write to {plan.out_dir}: {exc.strerror or exc}") from None
    failed = []
    if state.todo:
        try:
            with _terminate_as_interrupt(), open_client(args.scheduler, args.workers) as client:
                outcome = execute_runs(state.todo, client, plan.out_dir,
                                       progress=not args.no_progress)
        except KeyboardInterrupt:
            raise Interrupted("finished runs are kept; run the same command to resume") from None
        except (OSError, TimeoutError, ValueError) as exc:
            raise RunError(f"cannot run on Dask: {exc}") from None
        failed = outcome.failed
    summarise(plan.out_dir, [(s.case, s.seed) for s in plan.runs])
    if failed:
        print(f"{len(failed)} run(s) failed; messages in {plan.out_dir / 'failed.json'}, e.g. "
              f"{failed[0].case} seed {failed[0].seed}: {failed[0].error}", file=sys.stderr)
        return 1
    return 0
