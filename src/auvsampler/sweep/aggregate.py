"""Replicate statistics of a sweep, read from its run folders (nothing is re-run).

Per case and metric: the number of runs ``n``, the mean, the sample standard deviation and a
95 % interval for the mean, ``mean +- t(0.975, n-1) * sd / sqrt(n)`` (Student t over seeds;
no interval with a single run). Values that are missing or not finite in a summary are left
out of that metric.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from auvsampler.runs import SUMMARY_FILE
from auvsampler.sweep.execute import MANIFEST_FILE
from auvsampler.sweep.plan import RUNS_DIR, SEED_PREFIX

AGGREGATE_FILE = "aggregate.json"
CONFIDENCE = 0.95

# summary key -> (table heading, number format)
METRICS: dict[str, tuple[str, str]] = {
    "mae_final": ("MAE final C", ".5f"),
    "rmse_final": ("RMSE final C", ".5f"),
    "mae_hotspot_final": ("hotspot MAE C", ".5f"),
    "mae_time_mean": ("time-mean MAE C", ".5f"),
    "cells_sampled": ("cells", ".1f"),
    "distance_m": ("distance m", ".0f"),
}


@dataclass(frozen=True)
class RunRecord:
    """One finished run of a sweep: its case, seed, folder and summary."""

    case: str
    seed: int
    run_dir: Path
    summary: dict[str, Any]


@dataclass(frozen=True)
class Interval:
    """Mean and two-sided Student-t interval of a sample (low/high None when n < 2)."""

    n: int
    mean: float
    sd: float | None
    low: float | None
    high: float | None


def t_interval(values: Iterable[float], confidence: float = CONFIDENCE) -> Interval:
    """``mean +- t((1+c)/2, n-1) * sd / sqrt(n)`` of the finite values (sd with n-1)."""
    x = np.asarray([float(v) for v in values], float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        raise ValueError("no finite values to average")
    mean = float(x.mean())
    if x.size < 2:
        return Interval(1, mean, None, None, None)
    sd = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1)) * sd / math.sqrt(x.size)
    return Interval(int(x.size), mean, sd, mean - half, mean + half)


def _seed_of(name: str) -> int | None:
    if not name.startswith(SEED_PREFIX):
        return None
    tail = name[len(SEED_PREFIX):]
    return int(tail) if tail.isdigit() else None


def collect_runs(out_dir: str | Path) -> tuple[list[RunRecord], list[Path]]:
    """Every finished run under DIR/runs (sorted by case, seed) and the unfinished folders."""
    root = Path(out_dir) / RUNS_DIR
    if not root.is_dir():
        raise FileNotFoundError(f"{out_dir} is not a sweep folder: {root} does not exist")
    records, unfinished = [], []
    for case_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        seeds = [(s, p) for p in case_dir.iterdir() if p.is_dir()
                 and (s := _seed_of(p.name)) is not None]
        for seed, path in sorted(seeds):
            try:
                summary = json.loads((path / SUMMARY_FILE).read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, ValueError):
                summary = None
            if isinstance(summary, dict):
                records.append(RunRecord(case_dir.name, seed, path, summary))
            else:
                unfinished.append(path)
    return records, unfinished


def read_manifest(out_dir: str | Path) -> dict[str, Any]:
    """DIR/sweep.json (cases in sweep order and options), or ``{}`` if absent or unreadable."""
    try:
        doc = json.loads((Path(out_dir) / MANIFEST_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def case_order(records: Sequence[RunRecord], manifest: dict[str, Any]) -> list[str]:
    """Cases in the manifest's order, then any others found on disk, alphabetically."""
    found = {r.case for r in records}
    listed = [c.get("label") for c in manifest.get("cases", []) if isinstance(c, dict)]
    ordered = [c for c in dict.fromkeys(listed) if c in found]
    return ordered + sorted(found - set(ordered))


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    return float(value)


def aggregate(records: Sequence[RunRecord], order: Sequence[str] | None = None,
              settings: dict[str, dict[str, Any]] | None = None) -> dict[str, dict[str, Any]]:
    """Per case: ``n``, ``scenario``, ``settings``, ``seeds``, ``hours`` and, per metric M,
    ``M_mean``, ``M_sd``, ``M_ci95`` ([low, high], None without an interval) and ``M_n``."""
    by_case: dict[str, list[RunRecord]] = {}
    for r in records:
        by_case.setdefault(r.case, []).append(r)
    out: dict[str, dict[str, Any]] = {}
    for case in order if order is not None else sorted(by_case):
        runs = sorted(by_case.get(case, []), key=lambda r: r.seed)
        if not runs:
            continue
        scenarios = sorted({str(r.summary.get("scenario", "")) for r in runs})
        hours = [_number(r.summary.get("sim_seconds")) / 3600.0 for r in runs]
        entry: dict[str, Any] = {
            "n": len(runs),
            "scenario": scenarios[0] if len(scenarios) == 1 else scenarios,
            "settings": (settings or {}).get(case, {}),
            "seeds": [r.seed for r in runs],
            "hours": float(np.nanmean(hours)) if np.isfinite(hours).any() else None,
        }
        for key in METRICS:
            values = [_number(r.summary.get(key)) for r in runs]
            if not np.isfinite(values).any():
                continue
            iv = t_interval(values)
            entry[f"{key}_mean"] = iv.mean
            entry[f"{key}_sd"] = iv.sd
            entry[f"{key}_ci95"] = [iv.low, iv.high]
            entry[f"{key}_n"] = iv.n
        out[case] = entry
    return out


def aggregate_dir(out_dir: str | Path, only: Iterable[tuple[str, int]] | None = None
                  ) -> tuple[dict[str, dict[str, Any]], list[RunRecord], list[Path]]:
    """Aggregate the finished runs of a sweep folder (``only``: just these (case, seed))."""
    records, unfinished = collect_runs(out_dir)
    if only is not None:
        keep = set(only)
        records = [r for r in records if (r.case, r.seed) in keep]
        unfinished = [p for p in unfinished
                      if (p.parent.name, _seed_of(p.name)) in keep]
    manifest = read_manifest(out_dir)
    settings = {c["label"]: c.get("settings", {}) for c in manifest.get("cases", [])
                if isinstance(c, dict) and "label" in c}
    return aggregate(records, case_order(records, manifest), settings), records, unfinished


def write_aggregate(out_dir: str | Path, table: dict[str, dict[str, Any]]) -> Path:
    """DIR/aggregate.json: the method and the per-case statistics."""
    path = Path(out_dir) / AGGREGATE_FILE
    doc = {
        "interval": "95 % Student t over seeds: mean +- t(0.975, n-1) * sd / sqrt(n)",
        "metrics": list(METRICS),
        "cases": table,
    }
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def _cell(entry: dict[str, Any], key: str) -> str:
    fmt = METRICS[key][1]
    if f"{key}_mean" not in entry:
        return "-"
    mean = entry[f"{key}_mean"]
    low, high = entry[f"{key}_ci95"]
    if low is None:
        return f"{mean:{fmt}}"
    return f"{mean:{fmt}} \N{PLUS-MINUS SIGN} {(high - low) / 2:{fmt}}"


def format_table(table: dict[str, dict[str, Any]],
                 metrics: Sequence[str] = ("mae_final", "rmse_final", "mae_hotspot_final",
                                           "cells_sampled", "mae_time_mean")) -> str:
    """The summary table: one row per case, each metric as mean +- 95 % half-width."""
    head = ["case", "n", "h", *(METRICS[m][0] for m in metrics)]
    rows = []
    for case, e in table.items():
        hours = "-" if e.get("hours") is None else f"{e['hours']:.3g}"
        rows.append([case, str(e["n"]), hours, *(_cell(e, m) for m in metrics)])
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(h.ljust(w) if i == 0 else h.rjust(w)
                       for i, (h, w) in enumerate(zip(head, widths, strict=True)))]
    for r in rows:
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths, strict=True))))
    lines.append("mean \N{PLUS-MINUS SIGN} half-width of the 95 % interval (Student t over "
                 "seeds); n runs per case; h simulated hours")
    return "\n".join(lines)
