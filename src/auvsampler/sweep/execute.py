"""Running a sweep's missions on Dask: one future per run, results taken as they complete.

Each worker receives a :class:`~auvsampler.sweep.plan.RunSpec` (the whole mission as frozen
dataclasses, pickled) and writes the run folder itself, so a run that finished is on disk even
if the sweep is interrupted later. Workers need the ``auvsampler`` package, the data file of the
mission (the embedded field ships with the package) and the out dir at the same path: on a
remote cluster that means a shared file system.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import threading
import traceback
import uuid
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from auvsampler.sweep.plan import (
    FINISHED,
    INCOMPLETE,
    MISSING,
    RunSpec,
    SweepPlan,
    config_differences,
    run_status,
    written_without_samples,
)

FAILED_FILE = "failed.json"
MANIFEST_FILE = "sweep.json"


def run_task(spec: RunSpec) -> dict[str, Any]:
    """Worker side: simulate one run into its folder; returns a few figures of its summary."""
    from auvsampler.drive import run_mission

    result = run_mission(spec.mission, spec.run_dir, overwrite=True,
                         raw_samples=spec.raw_samples)
    s = result.summary
    return {"case": spec.case, "seed": spec.seed, "wall_seconds": s.get("wall_seconds"),
            "mae_final": s.get("mae_final")}


@dataclass
class RunState:
    """Which runs of a plan are to be done, and which are already on disk."""

    todo: list[RunSpec] = field(default_factory=list)
    finished: list[RunSpec] = field(default_factory=list)
    incomplete: list[RunSpec] = field(default_factory=list)
    changed: list[tuple[RunSpec, list[str]]] = field(default_factory=list)


def survey(plan: SweepPlan, *, rerun_changed: bool = False) -> RunState:
    """Sort the plan's runs: finished ones are skipped, missing and incomplete ones are to do.

    A finished run whose config.toml differs from the planned mission goes to ``changed``; with
    ``rerun_changed`` it is also to do (it will be overwritten).
    """
    state = RunState()
    for spec in plan.runs:
        status = run_status(spec.run_dir)
        if status == FINISHED:
            diffs = config_differences(spec.run_dir, spec.mission)
            if not diffs and spec.raw_samples and written_without_samples(spec.run_dir):
                diffs = ["written without its raw samples there (--no-samples), with them now"]
            if not diffs:
                state.finished.append(spec)
                continue
            state.changed.append((spec, diffs))
            if rerun_changed:
                state.todo.append(spec)
            continue
        if status == INCOMPLETE:
            state.incomplete.append(spec)
        assert status in (INCOMPLETE, MISSING)
        state.todo.append(spec)
    return state


@dataclass
class Failure:
    """A run that raised: where, and the error's message and traceback."""

    case: str
    seed: int
    run_dir: str
    error: str
    traceback: str

    def to_dict(self) -> dict[str, Any]:
        return {"case": self.case, "seed": self.seed, "run_dir": self.run_dir,
                "error": self.error, "traceback": self.traceback}


@dataclass
class Outcome:
    """What one invocation ran."""

    completed: list[RunSpec] = field(default_factory=list)
    failed: list[Failure] = field(default_factory=list)


@contextmanager
def open_client(scheduler: str | None = None, n_workers: int | None = None) -> Iterator[Any]:
    """A Dask client: on ``scheduler`` (an address) if given, else on a new local cluster.

    The local cluster runs ``n_workers`` processes (default: the number of cores) of one thread
    each, listening on 127.0.0.1 only, without a dashboard.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        if n_workers is not None:
            raise ValueError("--workers sets the size of the local cluster; "
                             "it cannot be used with --scheduler")
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    n = n_workers if n_workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise ValueError(f"--workers must be >= 1, got {n}")
    with _interrupt_ignored():  # the processes started now inherit it (see below)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None,
                               silence_logs=logging.CRITICAL,
                               # the scheduler's HTTP routes (health, metrics) on a free
                               # loopback port
                               scheduler_kwargs={"dashboard": False,
                                                 "dashboard_address": "127.0.0.1:0"})
    with cluster, Client(cluster) as client:
        yield client


@contextmanager
def _interrupt_ignored() -> Iterator[None]:
    """Ignore Ctrl-C (SIGINT) while the local cluster's worker processes start, so they keep
    ignoring it: a Ctrl-C reaches every process of the terminal's group, and the workers would
    each print a traceback. The sweep's own process stops them when it is interrupted."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _describe(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _write_json(path: Path, doc: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def write_failures(out_dir: Path, failures: Sequence[Failure]) -> Path | None:
    """DIR/failed.json with this invocation's failures; removed when there are none."""
    path = Path(out_dir) / FAILED_FILE
    if not failures:
        path.unlink(missing_ok=True)
        return None
    _write_json(path, [f.to_dict() for f in failures])
    return path


def write_manifest(plan: SweepPlan) -> Path:
    """DIR/sweep.json: the cases and options of the sweep (merged with an earlier one)."""
    path = plan.out_dir / MANIFEST_FILE
    cases = [c.to_dict() for c in plan.cases]
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
        labels = {c["label"] for c in cases}
        cases = [c for c in old.get("cases", []) if c.get("label") not in labels] + cases
    except (OSError, ValueError, AttributeError, TypeError):
        pass
    plan.out_dir.mkdir(parents=True, exist_ok=True)
    _write_json(path, {"cases": cases, "options": plan.options})
    return path


def execute(
    runs: Sequence[RunSpec],
    client: Any,
    out_dir: str | Path,
    *,
    progress: bool = True,
) -> Outcome:
    """Submit every run as a future and collect them with ``as_completed``.

    ``runs`` may come from several plans (sweep folders); failures are written to
    ``out_dir``.

    A run that raises is recorded (DIR/failed.json) and the others go on. On interruption the
    pending futures are cancelled; runs already written stay and a later call resumes.
    """
    import sys

    from distributed import as_completed
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    outcome = Outcome()
    if not runs:
        write_failures(out, [])
        return outcome
    token = uuid.uuid4().hex[:8]
    futures = {}
    for i, spec in enumerate(runs):  # the index keeps keys apart for runs of several folders
        key = f"sweep-{spec.case}-seed-{spec.seed}-{token}-{i}"
        futures[client.submit(run_task, spec, key=key, pure=False, retries=0)] = spec
    bar = tqdm(total=len(runs), unit="run", desc="sweep", file=sys.stderr, disable=not progress)
    try:
        for future in as_completed(futures):
            spec = futures[future]
            if future.status == "finished":
                outcome.completed.append(spec)
            else:
                try:
                    exc, tb = future.exception(), future.traceback()
                except Exception as lost:  # cancelled, or the scheduler went away
                    exc, tb = lost, None
                text = "".join(traceback.format_tb(tb)) if tb is not None else ""
                outcome.failed.append(
                    Failure(spec.case, spec.seed, str(spec.run_dir), _describe(exc), text))
                write_failures(out, outcome.failed)
                bar.write(f"sweep: {spec.case} seed {spec.seed} failed: {_describe(exc)}")
            future.release()
            bar.set_postfix_str(f"{spec.case} seed {spec.seed}", refresh=False)
            bar.update(1)
    except BaseException:
        client.cancel(list(futures))
        raise
    finally:
        bar.close()
        write_failures(out, outcome.failed)
    return outcome
