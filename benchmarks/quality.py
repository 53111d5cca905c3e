"""Map quality of the default against the lawnmower and the thesis's Sim 6, paired per seed.

Runs ``default``, ``lawnmower``, ``thesis-sim06`` and any ``--methods`` on every field area for
N seeds through the sweep machinery on Dask (sensor noise and launch jitter per seed as
``auvsampler sweep`` adds them; seed k of every method shares its noise seed and launch cells).
Per area and seed: ratio = metric(method) / metric(baseline); per area the mean ratio and its
95 % Student-t interval over seeds. Every method's distance is printed beside its MAE.

    python3 benchmarks/quality.py --fields suite --seeds 5 --json quality.json
    python3 benchmarks/quality.py --fields embedded my-area.nc --hours 4 --json q.json

``--3d`` compares over a volume of depth layers instead: ``volume`` against
``volume-yoyo-lawnmower`` (every leg a yo-yo over the layers) and ``volume-lawnmower`` (one
depth), all on the same distance budget, with the MAEs over the volume. Each area gets its
layers by the rule of ``benchmarks/quality_layers.py`` (``embedded`` keeps the ``volume``
scenario's own, laid out for that file); the depths are printed and written to the JSON.

    python3 benchmarks/quality.py --3d --fields suite --seeds 3 --json q3d.json

Runs are kept under ``--out`` (one sweep folder per area), without their raw samples unless
``--keep-samples``: a rerun resumes, and finished runs are read back instead of run again.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

from quality_fields import Area, PreparedArea, area_name, file_case
from quality_layers import LayeredArea, layered_area
from quality_paired import (
    GOAL,
    INTERVAL,
    LAWNMOWER,
    LAYER_LAWNMOWER,
    RATIOS,
    THESIS_SIM06,
    VOLUME_GOAL,
    VOLUME_RATIOS,
    YOYO_LAWNMOWER,
    area_report,
)
from quality_paired import overall as overall_report

from auvsampler.mission.config import ConfigError, MissionConfig
from auvsampler.mission.scenarios import load_scenario
from auvsampler.sweep.aggregate import aggregate_dir, collect_runs, write_aggregate
from auvsampler.sweep.execute import FAILED_FILE, execute, open_client, survey, write_manifest
from auvsampler.sweep.plan import SweepPlan, base_mission, build_plan, parse_set
from oceanserver import open_field

MIN_SEEDS = 2


class Mode(NamedTuple):
    """What one kind of benchmark compares: its methods (the primary first), its paired
    ratios, the ratio whose worst area is named, the ratios' column heads."""

    prefix: str
    methods: tuple[str, ...]
    ratios: Mapping[str, tuple[str, str]]
    goal: str
    short: Mapping[str, str]

    @property
    def primary(self) -> str:
        return self.methods[0]


PLANE = Mode("quality", ("default", LAWNMOWER, THESIS_SIM06), RATIOS, GOAL, {
    "ratio_final_vs_lawnmower": "final/lawn", "ratio_time_mean_vs_lawnmower": "time/lawn",
    "ratio_hotspot_vs_lawnmower": "hotspot/lawn", "ratio_final_vs_thesis_sim06": "final/sim06",
    "ratio_front_vs_lawnmower": "front/lawn",
    "ratio_front_position_vs_lawnmower": "position/lawn",
    "ratio_excursion_vs_lawnmower": "excursion/lawn"})
VOLUME = Mode("quality-3d", ("volume", YOYO_LAWNMOWER, LAYER_LAWNMOWER), VOLUME_RATIOS,
              VOLUME_GOAL, {
    "ratio_final_vs_yoyo_lawnmower": "final/yoyo", "ratio_time_mean_vs_yoyo_lawnmower": "time/yoyo",
    "ratio_hotspot_vs_yoyo_lawnmower": "hotspot/yoyo",
    "ratio_final_vs_layer_lawnmower": "final/layer",
    "ratio_time_mean_vs_layer_lawnmower": "time/layer",
    "ratio_hotspot_vs_layer_lawnmower": "hotspot/layer",
    "ratio_front_vs_yoyo_lawnmower": "front/yoyo",
    "ratio_front_position_vs_yoyo_lawnmower": "position/yoyo",
    "ratio_excursion_vs_yoyo_lawnmower": "excursion/yoyo"})
FEATURE_WORDS = ("front", "excursion")
"""Ratios with these words in their keys go in the table of the truth's features."""


def _default_out(mode: Mode, hours: float | None, truth: str = "model",
                 settings: list[tuple[str, Any]] | None = None) -> Path:
    """``<prefix>[-forecast-error]-<hours>h[-KEY=VALUE...]`` in the cache folder (hours: the
    primary scenario's if None): one folder per regime."""
    from auvsampler.cache import cache_dir

    if hours is None:
        hours = load_scenario(mode.primary).duration_h
    name = f"{mode.prefix}{'' if truth == 'model' else '-' + truth}-{hours:g}h"
    for key, value in settings or ():
        name += f"-{key}={value}"
    return cache_dir() / area_name(name)


TRUTHS = ("model", "forecast-error")
"""``--truth``: the truth from the forecast's own run (its last step, averaged into the prior)
or one the forecast has not seen (a later step, the water moved 1-3 km)."""


def suite_cases(stack: contextlib.ExitStack, truth: str = "model") -> list[Area]:
    """The development suite's areas on the NorKyst-800m subset (fetched into the cache); the
    file is read once and stays open until ``stack`` closes. ``truth = "forecast-error"``:
    each area's forecast-error variant (:func:`auvsampler.field_suite.forecast_error_mission`)."""
    try:
        from auvsampler import field_suite
    except ImportError:
        raise ConfigError("the development suite of areas is not in this version; give data "
                          "files with --fields FILE...") from None
    if not field_suite.SUITE_AREAS:
        raise ConfigError("the development suite lists no areas")
    try:
        path = field_suite.norkyst_subset_path()
    except field_suite.SuiteDataError as exc:
        raise ConfigError(str(exc)) from None
    field = stack.enter_context(open_field(path))
    place = (field_suite.forecast_error_mission if truth == "forecast-error"
             else field_suite.area_mission)
    return [PreparedArea(area.name, functools.partial(place, area=area, data_path=path,
                                                      field=field))
            for area in field_suite.SUITE_AREAS]


def forecast_error_case(case: Area) -> Area:
    """A data file's area with a truth its forecast has not seen: the prior from every step
    but the last, the truth the last step with the water moved 2 km north-east."""
    def prepare(mission: MissionConfig) -> MissionConfig:
        from auvsampler.field_suite import last_step_error

        try:
            return last_step_error(case.prepare(mission), (1414.2, 1414.2))
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    return PreparedArea(case.name, prepare)


def field_cases(specs: list[str], stack: contextlib.ExitStack,
                only: list[str] | None = None, truth: str = "model") -> list[Area]:
    """``suite`` and data files (``embedded``: the shipped field) as areas, names unique;
    ``only``: just the areas of those names; ``truth``: one of :data:`TRUTHS`."""
    cases: list[Area] = []
    for spec in specs:
        if spec == "suite":
            cases.extend(suite_cases(stack, truth))
        else:
            case = file_case(spec)
            cases.append(forecast_error_case(case) if truth == "forecast-error" else case)
    names = [c.name for c in cases]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ConfigError(f"two areas are named {repeated[0]!r} (the same file twice, or files "
                          "with the same name)")
    if only:
        unknown = [n for n in only if n not in names]
        if unknown:
            raise ConfigError(f"no area {unknown[0]!r} among {', '.join(names)}")
        cases = [c for c in cases if c.name in only]
    return cases


def layered_cases(cases: list[Area], scenario: MissionConfig) -> list[LayeredArea]:
    """Every area with its depth layers for ``scenario`` (a volume mission): ``embedded``
    keeps the scenario's own layers, the others get theirs by the rule of
    ``benchmarks/quality_layers.py``."""
    out = []
    for case in cases:
        try:
            if case.name == "embedded":
                out.append(LayeredArea(case.name, scenario.grid.depths_m, case.prepare))
            else:
                out.append(layered_area(case.name, case.prepare, scenario))
        except ValueError as exc:  # ConfigError, or an area without sea
            raise ConfigError(f"area {case.name}: {exc}") from None
    return out


def budget_m(mission: MissionConfig) -> float:
    """The fleet's distance budget: each vehicle's speed times its time in the mission."""
    duration_s = mission.duration_h * 3600.0
    return sum(v.speed_m_s * max(0.0, duration_s - v.start_time_s) for v in mission.vehicles)


def _plans(cases: list[Area], methods: list[str], args: argparse.Namespace
           ) -> list[tuple[Area, SweepPlan]]:
    out = []
    for case in cases:
        try:
            plan = build_plan(methods, args.seeds, args.out / case.name, hours=args.hours,
                              fixed=args.fixed, prepare=case.prepare,
                              raw_samples=args.keep_samples)
        except ValueError as exc:  # ConfigError, or an area without sea
            raise ConfigError(f"area {case.name}: {exc}") from None
        out.append((case, plan))
    return out


def _labels(plan: SweepPlan) -> list[str]:
    return [c.label for c in plan.cases]


def _report(plan: SweepPlan, mode: Mode) -> dict[str, Any]:
    labels = _labels(plan)
    wanted = {(s.case, s.seed) for s in plan.runs}
    try:
        found = collect_runs(plan.out_dir)[0]
    except FileNotFoundError:  # no run of this area finished
        found = []
    records = [r for r in found if (r.case, r.seed) in wanted]
    doc = area_report(records, labels, labels[0], mode.ratios)
    doc["distance_budget_m"] = budget_m(plan.runs[0].mission)
    doc["data_file"] = str(plan.runs[0].mission.data_path())
    doc["centre_latlon_deg"] = plan.runs[0].mission.grid.centre_latlon_deg
    doc["depths_m"] = list(plan.runs[0].mission.grid.depths_m)
    if records:
        write_aggregate(plan.out_dir, aggregate_dir(plan.out_dir, wanted)[0])
    return doc


def _ratio_cell(r: dict[str, Any] | None) -> str:
    if r is None:
        return "-"
    low, high = r["ci95"]
    return f"{r['mean']:.2f}" if low is None else f"{r['mean']:.2f} [{low:.2f}, {high:.2f}]"


def _mc(v: float | None) -> str:
    return "-" if v is None else f"{v * 1e3:.2f}"


def _plain(v: float | None, spec: str, scale: float = 1.0) -> str:
    return "-" if v is None else f"{v * scale:{spec}}"


def _columns(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) if i < 2 else c.rjust(w)
                      for i, (c, w) in enumerate(zip(r, widths, strict=True))) for r in rows]


def _ratio_table(fields: dict[str, Any], overall: dict[str, Any], methods: list[str],
                 short: Mapping[str, str], head: list[str], values: Any) -> list[str]:
    """Per area one row per method: ``values(entry)`` and the ``short`` ratios; then the mean
    of areas."""
    rows = []
    for area, doc in fields.items():
        for m in methods:
            e = doc["methods"][m]
            rows.append([area, m, str(e["n"]), *values(e),
                         *(_ratio_cell(e.get(k)) for k in short)])
            area = ""
    for m in methods:
        o = overall["methods"][m]
        rows.append(["mean of areas" if m == methods[0] else "", m, "",
                     *[""] * (len(head) - 3),
                     *("-" if o.get(k) is None else f"{o[k]:.2f}" for k in short)])
    return _columns([[*head, *short.values()], *rows])


def format_table(fields: dict[str, Any], overall: dict[str, Any], methods: list[str],
                 mode: Mode = PLANE) -> str:
    """Per area one row per method: MAEs (1e-3 C), distance (km) and paired ratios; then the
    truth's features (front MAE, front position, excursion-set error) and their ratios; then
    each area's prior errors."""
    main = {k: v for k, v in mode.short.items() if not any(w in k for w in FEATURE_WORDS)}
    feats = {k: v for k, v in mode.short.items() if any(w in k for w in FEATURE_WORDS)}

    def maes(e: dict[str, Any]) -> list[str]:
        km = "-" if e["distance_m_mean"] is None else f"{e['distance_m_mean'] / 1e3:.1f}"
        return [_mc(e["mae_final_mean"]), _mc(e["mae_time_mean_mean"]),
                _mc(e["mae_hotspot_final_mean"]), km]

    def features(e: dict[str, Any]) -> list[str]:
        return [_mc(e.get("mae_front_final_mean")),
                _plain(e.get("front_position_final_m_mean"), ".0f"),
                _plain(e.get("excursion_error_final_mean"), ".1f", 100.0)]

    lines = _ratio_table(fields, overall, methods, main,
                         ["area", "method", "n", "final", "time-mean", "hotspot", "km"], maes)
    lines += ["", "the truth's features at the end:"]
    lines += _ratio_table(fields, overall, methods, feats,
                          ["area", "method", "n", "front", "position m", "excursion %"],
                          features)
    lines += ["", "prior against the truth (MAE, hotspot and front MAE in 1e-3 C, front "
              "position in m, excursion-set error in %):"]
    for area, doc in fields.items():
        p = doc.get("prior") or {}
        lines.append(f"  {area}: MAE {_mc(p.get('mae_prior'))}, hotspot "
                     f"{_mc(p.get('mae_hotspot_prior'))}, front {_mc(p.get('mae_front_prior'))}"
                     f", position {_plain(p.get('front_position_prior_m'), '.0f')}, excursion "
                     f"{_plain(p.get('excursion_error_prior'), '.1f', 100.0)}")
    budgets = {f"{d['distance_budget_m'] / 1e3:.1f}" for d in fields.values()}
    budget = (f"{budgets.pop()} km in every area" if len(budgets) == 1 else ", ".join(
        f"{a} {d['distance_budget_m'] / 1e3:.1f} km" for a, d in fields.items()))
    volume = any(len(d["depths_m"]) > 1 for d in fields.values())
    for a, d in fields.items() if volume else ():
        lines.append(f"layers of {a}: {', '.join(f'{z:g}' for z in d['depths_m'])} m; final "
                     "MAE per layer " + "; ".join(
                         f"{m} {' '.join(_mc(v) for v in d['methods'][m]['mae_final_layers_mean'])}"
                         for m in methods if "mae_final_layers_mean" in d["methods"][m]))
    lines += [
        f"MAE in 1e-3 C (mean over seeds{', over the volume' if volume else ''}); km: fleet "
        f"distance travelled (budget {budget})",
        "ratios: mean over seeds of metric(method) / metric(baseline) on the same seed "
        "[95 % Student-t interval]",
    ]
    worst = overall.get("worst_field")
    if worst is not None:
        metric, base = mode.ratios[mode.goal]
        lines.append(f"{methods[0]}: worst area {worst}, {metric} "
                     f"{overall[f'worst_{mode.goal}']:.2f}x {base}'s")
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--fields", nargs="+", default=["suite"], metavar="suite|FILE",
                   help="areas: 'suite' (the development suite), 'embedded' or data files, "
                   "each on its default grid (default: suite)")
    p.add_argument("--3d", dest="volume", action="store_true",
                   help="over a volume of depth layers: volume vs the yo-yo and the one-depth "
                   "lawnmower (default: one depth, default vs lawnmower and thesis-sim06)")
    p.add_argument("--truth", choices=TRUTHS, default="model",
                   help="the truth: 'model', the forecast file's last step (the prior averages "
                   "it); 'forecast-error', one the forecast has not seen: suite areas their "
                   "02 UTC step with the water moved 1-3 km, the prior from 00-01 UTC; a data "
                   "file its last step moved 2 km north-east, the prior from the steps before "
                   "(default: model)")
    p.add_argument("--areas", nargs="+", metavar="NAME",
                   help="only these of the areas (e.g. suite areas: front smooth)")
    p.add_argument("--seeds", type=int, default=5, help="seeds per method and area (default 5)")
    p.add_argument("--methods", nargs="+", default=[], metavar="SCENARIO",
                   help="more scenarios (names or mission TOML files) to compare")
    p.add_argument("--hours", type=float, help="mission hours (default: the scenarios', 13)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a mission setting of every run, e.g. grid.nx=20 (repeatable)")
    p.add_argument("--workers", type=int, help="local cluster workers (default: cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler instead")
    p.add_argument("--out", type=Path, help="run folders, one sweep folder per area (default: "
                   "quality[-3d]-<hours>h in ~/.cache/auvsampler or $AUVSAMPLER_CACHE)")
    p.add_argument("--rerun-changed", action="store_true",
                   help="rerun finished runs whose settings differ from this benchmark's")
    p.add_argument("--keep-samples", action="store_true",
                   help="write every run folder with its raw samples (samples.csv, samples.nc; "
                        "by default they are left out: the figures come from the summaries)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", metavar="FILE", required=True, help="write the figures as JSON")
    return p


def _fail(message: str) -> int:
    print(f"quality: {message}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    t0 = time.perf_counter()
    if args.seeds < MIN_SEEDS:
        return _fail(f"--seeds must be >= {MIN_SEEDS} for an interval, got {args.seeds}")
    mode = VOLUME if args.volume else PLANE
    methods = list(dict.fromkeys([*mode.methods, *args.methods]))
    try:
        args.fixed = [parse_set(s) for s in args.set]
        args.out = (args.out or _default_out(mode, args.hours, args.truth, args.fixed)
                    ).expanduser().resolve()
        with contextlib.ExitStack() as stack:
            cases = field_cases(args.fields, stack, args.areas, args.truth)
            if args.volume:
                cases = layered_cases(cases, base_mission(mode.primary, args.fixed))
            plans = _plans(cases, methods, args)
    except ConfigError as exc:
        return _fail(str(exc))
    todo, finished = [], 0
    for _, plan in plans:
        state = survey(plan, rerun_changed=args.rerun_changed)
        if state.changed and not args.rerun_changed:
            spec, diffs = state.changed[0]
            return _fail(f"finished runs in {plan.out_dir} were made with other settings, e.g. "
                         f"{spec.run_dir} ({'; '.join(diffs)}); use another --out or "
                         "--rerun-changed")
        write_manifest(plan)
        todo += state.todo
        finished += len(state.finished)
    labels = _labels(plans[0][1])
    print(f"quality: {len(plans)} area(s) x {len(labels)} methods x {args.seeds} seeds; "
          f"{finished} runs already in {args.out}, {len(todo)} to run", flush=True)
    failed = []
    if todo:
        try:
            with open_client(args.scheduler, args.workers) as client:
                failed = execute(todo, client, args.out, progress=not args.no_progress).failed
        except KeyboardInterrupt:
            print("interrupted: finished runs are kept; run the same command to resume",
                  file=sys.stderr)
            return 130
        except (OSError, TimeoutError, ValueError) as exc:
            return _fail(f"cannot run on Dask: {exc}")
    fields = {case.name: _report(plan, mode) for case, plan in plans}
    overall = overall_report(fields, labels, labels[0], mode.ratios, mode.goal)
    wall_s = time.perf_counter() - t0
    print(format_table(fields, overall, labels, mode))
    print(f"wall time: {wall_s:.1f} s for {len(todo)} run(s) ({finished} read back)")
    doc = {
        "methods": labels, "primary": labels[0], "seeds": args.seeds,
        "hours": args.hours if args.hours is not None else plans[0][1].runs[0].mission.duration_h,
        "volume": args.volume, "truth": args.truth, "set": dict(args.fixed),
        "interval": INTERVAL,
        "ratios": {k: {"metric": m, "baseline": b} for k, (m, b) in mode.ratios.items()},
        "out": str(args.out), "wall_s": wall_s, "runs_run": len(todo),
        "runs_failed": len(failed), "fields": fields, "overall": overall,
    }
    Path(args.json).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    print(f"json: {args.json}")
    if failed:
        print(f"{len(failed)} run(s) failed; messages in {args.out / FAILED_FILE}, e.g. "
              f"{failed[0].case} seed {failed[0].seed}: {failed[0].error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
