"""What a soak must show afterwards, read from the run folders, the actors' logs and IMC logs,
and the vehicles' output (see soak.py)."""

from __future__ import annotations

import datetime
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from soak_lsf import IGNORED_STOP, lsf_figures
from soak_processes import Fleet

from auvsampler.imc.lsf import read_lsf
from auvsampler.runs.actor_log import read_log
from auvsampler.runs.reader import RunFolder
from auvsampler.vehicle_sim.followref import PATH_ERROR, TIMEOUT_ERROR

SIGKILL_EXIT = -9
LATE_CELL_S = 600.0
"""A peer's cells closed in the mission's last this many seconds may not have arrived yet."""
DEAD_SOURCE_S = 60.0
"""A vehicle that reaches its reference while its actor is dead fails the plan with the
path-control error 5 s of its time later (as DUNE does); within this many wall seconds of a
kill that is the fault injected, not the actor's."""
GAP_S = 5.0
"""A pause between two samples longer than this is reported."""
QUOTED_LINES = 20
"""Lines of the vehicle's output with a FollowReference error quoted in the report, at most."""


@dataclass(frozen=True)
class Fault:
    """One fault as injected: what, on which vehicle, at each actor's mission time."""

    what: str
    vehicle: int
    times_s: tuple[float, float]
    wall_s: float
    """POSIX wall time of the injection."""


STOP_REASONS = ("mission time over", "distance budget spent")
"""The ends of a mission that ran to its end."""


@dataclass
class VehicleResult:
    name: str
    failures: list[str] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)
    quotes: list[str] = field(default_factory=list)
    """The vehicle's FollowReference error lines and its plan FAILURE replies, verbatim."""


def _outage_windows(done: list[Fault], k: int) -> dict[str, list[tuple[float, float]]]:
    """Windows of each fault (start, end) in the mission time of vehicle ``k``'s actor."""
    windows: dict[str, list[tuple[float, float]]] = {"ocean": [], "vehicle": [], "actor": [],
                                                     "silence": []}
    opened: dict[str, float] = {}
    for fault in done:
        j, now = fault.vehicle, fault.times_s[k]
        kind, _, edge = fault.what.partition("_")
        if kind == "actor" and j == k:
            windows["actor"].append((now, now))
        elif kind in ("ocean", "silence") or (kind == "vehicle" and j == k):
            if edge in ("down", "on"):
                opened[kind] = now
            elif kind in opened:
                windows[kind].append((opened.pop(kind), now))
    return windows


def _sample_gaps(times: list[float], windows: dict[str, list[tuple[float, float]]]
                 ) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """Pauses between samples: (explained by an actor restart or a reboot, unexplained)."""
    explained, unexplained = [], []
    for a, b in zip(times, times[1:], strict=False):
        if b - a <= GAP_S:
            continue
        cause = [w for kind in ("actor", "vehicle") for w in windows[kind]
                 if w[0] - GAP_S <= b and a <= w[1] + GAP_S * 60]
        (explained if cause else unexplained).append((a, b))
    return explained, unexplained


def _clock_offset_s(done: list[Fault], k: int) -> float:
    """How far the other actor's mission clock is ahead of vehicle ``k``'s at the last fault
    (0 without one; each actor's mission starts when it has placed its vehicle, and a rebooted
    vehicle's clock may come back elsewhere)."""
    for f in reversed(done):
        if f.what.startswith("ocean"):
            return f.times_s[1 - k] - f.times_s[k]
    return 0.0


def _line_wall_s(line: str) -> float | None:
    """The wall time a logging line begins with (``2026-12-18 10:22:48,352 ...``)."""
    try:
        stamp = datetime.datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S,%f")
    except ValueError:
        return None
    return stamp.timestamp()


def _vehicle_errors(paths: list[Path], dead_wall_s: list[float] | None = None
                    ) -> tuple[int, int, int, list[str], list[str]]:
    """In the vehicle's output files: reference timeouts, path-control errors while the actor
    ran, those within :data:`DEAD_SOURCE_S` of its actor being killed (``dead_wall_s``), the
    plan failures (a vehicle-sim's "reply FAILURE" lines) and the error lines themselves."""
    timeouts = path_errors = dead = 0
    failures: list[str] = []
    lines: list[str] = []
    for path in paths:
        text = path.read_text(errors="replace") if path.exists() else ""
        for ln in text.splitlines():
            if "reply FAILURE" in ln and IGNORED_STOP not in ln:
                failures.append(ln)
            if TIMEOUT_ERROR in ln:
                timeouts += 1
            elif PATH_ERROR in ln:
                t = _line_wall_s(ln)
                if t is not None and any(0 <= t - k <= DEAD_SOURCE_S
                                         for k in dead_wall_s or ()):
                    dead += 1
                    continue
                path_errors += 1
            else:
                continue
            lines.append(f"{path.name}: {ln.strip()}")
    return timeouts, path_errors, dead, failures, lines


def _median(values: list[float]) -> float | None:
    ordered = sorted(values)
    return round(ordered[len(ordered) // 2], 1) if ordered else None


def check_run(fleet: Fleet, k: int, done: list[Fault], since_s: float = 0.0) -> VehicleResult:
    """Every check of one vehicle's run (DUNE's own logs begun since POSIX ``since_s``)."""
    name, other = fleet.names[k], fleet.names[1 - k]
    res = VehicleResult(name)
    fail = res.failures.append
    kills = sum(1 for f in done if f.what == "actor_kill" and f.vehicle == k)
    exits = fleet.actor_exits[k]
    if exits.count(SIGKILL_EXIT) != kills or not exits or exits[-1] != 0:
        fail(f"actor exits {exits} (expected {kills} SIGKILL then 0)")
    try:
        run = RunFolder.load(fleet.run_dir(k))
        summary = run.summary
    except (OSError, ValueError, KeyError) as exc:
        fail(f"run folder incomplete: {exc}")
        return res
    pv = summary.get("per_vehicle", {}).get(name, {})
    if pv.get("stop_reason") not in STOP_REASONS:
        fail(f"stop reason {pv.get('stop_reason')!r}")
    if summary.get("resumes") != kills:
        fail(f"{summary.get('resumes')} resumes recorded, {kills} kills")
    if summary.get("ocean_samples_missing", 0) != 0:
        fail(f"{summary['ocean_samples_missing']} ocean samples missing")
    folders = sorted(fleet.run_dir(k).glob("imc-*"))
    if len(folders) != kills + 1:
        fail(f"{len(folders)} IMC log folders, expected {kills + 1}")
    for folder in folders:
        missing = [n for n in ("Data.lsf.gz", "IMC.xml.gz") if not (folder / n).is_file()]
        if missing:
            fail(f"{folder.name} lacks {', '.join(missing)}")
            continue
        try:
            sum(1 for _ in read_lsf(folder / "Data.lsf.gz"))
        except ValueError as exc:
            fail(f"{folder.name}: {exc}")
    log = read_log(fleet.log_of(k))
    sample_t = [r["t"] for r in log if r["k"] == "sample"]
    own = [r["id"] for r in log if r["k"] == "cell"]
    peer = [r["id"] for r in log if r["k"] == "peer_cell"]
    if len(set(sample_t)) != len(sample_t):
        fail(f"{len(sample_t) - len(set(sample_t))} samples logged twice")
    if sorted(sample_t) != sample_t:
        fail("samples out of time order")
    seqs = sorted(int(i.rpartition("/")[2]) for i in own)
    if seqs != list(range(len(seqs))):
        fail(f"own cell numbering has gaps or repeats ({len(seqs)} cells, last {seqs[-1:]})")
    if len(set(peer)) != len(peer):
        fail(f"{len(peer) - len(set(peer))} peer cells assimilated twice")
    csv_ids = list(run.cells["sample_id"])
    if len(set(csv_ids)) != len(csv_ids):
        fail("cells.csv holds a cell twice")
    other_log = read_log(fleet.log_of(1 - k))
    offset_s = _clock_offset_s(done, k)
    end_t = min(max((r["t"] for r in other_log if "t" in r), default=0.0),
                max((r["t"] for r in log if "t" in r), default=0.0) + offset_s)
    theirs = {r["id"] for r in other_log if r["k"] == "cell" and r["t"] < end_t - LATE_CELL_S}
    lacking = theirs - set(peer)
    if lacking:
        fail(f"{len(lacking)} cells of {other} never arrived (of {len(theirs)})")
    windows = _outage_windows(done, k)
    explained, unexplained = _sample_gaps(sample_t, windows)
    if unexplained:
        fail(f"{len(unexplained)} unexplained pauses in sampling, e.g. {unexplained[:3]}")
    kill_wall = [f.wall_s for f in done if f.what == "actor_kill" and f.vehicle == k]
    dune_logs = fleet.dune_log_outputs(k, since_s)
    timeouts, path_errors, dead_source, plan_failures, lines = _vehicle_errors(
        [fleet.vehicle_output(k)], kill_wall)
    log_timeouts, log_path_errors, _, _, log_lines = _vehicle_errors(dune_logs)
    if timeouts or path_errors or log_timeouts or log_path_errors:
        fail(f"vehicle reported {timeouts} '{TIMEOUT_ERROR}' and {path_errors} "
             f"'{PATH_ERROR}' while its actor ran (its own log: {log_timeouts} and "
             f"{log_path_errors})")
    imc, replies = lsf_figures(fleet.run_dir(k), name)
    res.quotes = (lines + log_lines)[:QUOTED_LINES] + [f"plan FAILURE reply: {r!r}"
                                                       for r in replies[:QUOTED_LINES]]
    recv = [r for r in log if r["k"] == "peer_cell"]
    delays = sorted(r["recv_t"] - r["t"] for r in recv if "recv_t" in r)
    reached_m = [r["distance_m"] for r in log if r["k"] == "waypoint"
                 and r["event"] == "reached" and "distance_m" in r]
    res.figures = {
        "samples": len(sample_t), "own cells": len(own), "peer cells": len(peer),
        "peer cells lacking at end": len(lacking),
        "pauses > 5 s (restart/reboot)": len(explained),
        "longest pause s": round(max((b - a for a, b in explained + unexplained),
                                     default=0.0), 1),
        "plan restarts": pv.get("plan_restarts"), "plan failures": len(plan_failures),
        "path errors, actor dead": dead_source,
        "waypoints reached": pv.get("waypoints_reached"),
        "reached at median m": _median(reached_m),
        "reached at max m": round(max(reached_m), 1) if reached_m else None,
        **imc,
        f"'{TIMEOUT_ERROR}'": timeouts, f"'{PATH_ERROR}'": path_errors,
        "messages sent": summary.get("messages_sent"),
        "bytes sent": summary.get("message_bytes_sent"),
        "peer cell delay median s": _median(delays),
        "peer cell delay max s": round(delays[-1], 1) if delays else None,
        "final MAE C": round(pv["mae_final"], 4) if pv.get("mae_final") is not None else None,
        "distance km": round(pv.get("distance_m", 0) / 1e3, 1),
    }
    if dune_logs:
        res.figures["DUNE log files read"] = len(dune_logs)
    return res


def print_report(results: list[VehicleResult], done: list[Fault], wall_s: float,
                 speed_factor: float, out: Path) -> int:
    """Print the faults, figures and checks; 0 when every check passed."""
    print(f"\nsoak: {len(done)} faults injected, {wall_s / 60.0:.1f} min wall at speed factor "
          f"{speed_factor:g}; output in {out}")
    keys = list(dict.fromkeys(key for r in results for key in r.figures))
    width = max(32, *(len(key) + 2 for key in keys))
    print(f"{'':{width}s}" + "".join(f"{r.name:>20s}" for r in results))
    for key in keys:
        print(f"{key:{width}s}" + "".join(f"{r.figures.get(key)!s:>20s}" for r in results))
    for r in results:
        for quote in r.quotes:
            print(f"{r.name}: {quote}")
    report = {"wall_s": round(wall_s, 1), "speed_factor": speed_factor,
              "faults": [{"fault": f.what, "vehicle": results[f.vehicle].name,
                          "mission_s": {r.name: round(t, 1) for r, t in zip(results, f.times_s,
                                                                             strict=True)}}
                         for f in done],
              "vehicles": {r.name: {"figures": r.figures, "failures": r.failures,
                                    "quotes": r.quotes} for r in results}}
    (out / "soak.json").write_text(json.dumps(report, indent=2) + "\n")
    failed = [f"{r.name}: {f}" for r in results for f in r.failures]
    for f in failed:
        print("FAIL", f)
    print("soak: all checks passed" if not failed else f"soak: {len(failed)} checks failed")
    return 1 if failed else 0
