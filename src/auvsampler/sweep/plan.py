"""What a sweep runs: every scenario x variation x seed as one :class:`RunSpec`.

A *case* is one scenario with one combination of ``--vary`` values; its label names the run
folders' parent, ``<scenario>[__key=value...]``. Seed ``k`` of a sweep (``k = 0 .. N-1``) is the
case's mission with ``with_overrides(seed=k)``; the seed drives the sensor noise, the link
losses and the launch jitter below.

Replicates need something that differs between seeds. The built-in scenarios have no sensor
noise and perfect links, so two seeds would give the very same run. A sweep therefore, unless
told otherwise, (1) adds sensor noise of :data:`DEFAULT_NOISE_SD_C` to scenarios that have none
(the GP's own assumed measurement noise, tau = 0.005 C) and (2) launches each vehicle from a
seeded cell within :data:`DEFAULT_START_JITTER_CELLS` cells (in x and y) of the scenario's
launch cell, inside the grid and at sea. The draw of vehicle ``i`` depends only on ``(seed, i)``,
its scenario launch cell and the land mask, so cases that launch from the same cells of the same
area share launch positions seed by seed (paired replicates across scenarios).
"""

from __future__ import annotations

import itertools
import json
import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.mission import (
    ConfigError,
    GridConfig,
    MissionConfig,
    TruthConfig,
    mission_to_toml,
)
from auvsampler.sweep.missions import (
    DEFAULT_NOISE_SD_C,
    DEFAULT_START_JITTER_CELLS,
    Prepare,
    Scalar,
    Setting,
    base_mission,
    build_mission,
    grid_land,
    jitter_start_cells,
    land_if_readable,
    seeded_mission,
)

# the missions' names, also importable from here
__all__ = [
    "DEFAULT_NOISE_SD_C", "DEFAULT_START_JITTER_CELLS", "FINISHED", "INCOMPLETE", "MISSING",
    "Case", "Prepare", "RunSpec", "Scalar", "Setting", "SweepPlan", "base_mission",
    "build_mission", "build_plan", "case_label", "config_differences", "format_value",
    "grid_land", "jitter_start_cells", "parse_scalar", "parse_set", "parse_vary", "run_dir",
    "run_status", "seeded_mission",
]

RUNS_DIR = "runs"
SEED_PREFIX = "seed-"
CASE_SEPARATOR = "__"



@dataclass(frozen=True)
class Case:
    """One scenario with one combination of varied settings."""

    label: str
    scenario: str
    source: str
    settings: tuple[Setting, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "scenario": self.scenario, "source": self.source,
                "settings": dict(self.settings)}


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: what a worker needs (the whole mission, no file but the out dir)."""

    case: str
    seed: int
    mission: MissionConfig
    run_dir: Path
    raw_samples: bool = True
    """Whether the run folder gets samples.csv and samples.nc."""


@dataclass(frozen=True)
class SweepPlan:
    """Every run of a sweep, in submission order (seed-major), and how it was asked for."""

    out_dir: Path
    cases: tuple[Case, ...]
    seeds: tuple[int, ...]
    runs: tuple[RunSpec, ...]
    options: dict[str, Any]


# -- parsing of --vary and --set -------------------------------------------------------------
def parse_scalar(text: str) -> Scalar:
    """A TOML scalar (number, boolean, quoted string) or, failing that, the bare text."""
    text = text.strip()
    if not text:
        raise ConfigError("empty value")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"value {text!r} is not a finite number")
    if not isinstance(value, bool | int | float | str):
        raise ConfigError(f"value {text!r} must be a number, boolean or string")
    return value


def _split_values(text: str) -> list[str]:
    """Split ``a,b,"c,d"`` on the commas outside double quotes."""
    parts: list[str] = []
    current: list[str] = []
    quoted = False
    for ch in text:
        if ch == '"':
            quoted = not quoted
        if ch == "," and not quoted:
            parts.append("".join(current))
            current = []
        else:
            current.append(ch)
    if quoted:
        raise ConfigError(f"unbalanced quote in {text!r}")
    parts.append("".join(current))
    return parts


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise ConfigError(f"{option} expects KEY=VALUE, got {text!r}")
    return key, values


def parse_vary(text: str) -> tuple[str, tuple[Scalar, ...]]:
    """``key=v1,v2,...`` -> (key, values); values are TOML scalars, bare words are strings."""
    key, values = _split_assignment(text, "--vary")
    try:
        parsed = tuple(parse_scalar(v) for v in _split_values(values))
    except ConfigError as exc:
        raise ConfigError(f"--vary {key}: {exc}") from None
    if len(set(map(repr, parsed))) != len(parsed):
        raise ConfigError(f"--vary {key}: a value is repeated in {values!r}")
    return key, parsed


def parse_set(text: str) -> Setting:
    """``key=value`` -> (key, value) for a setting applied to every run."""
    key, value = _split_assignment(text, "--set")
    try:
        return key, parse_scalar(value)
    except ConfigError as exc:
        raise ConfigError(f"--set {key}: {exc}") from None


# -- labels and folders -----------------------------------------------------------------------
_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]")


def format_value(value: Scalar) -> str:
    """A setting's value as it appears in a case label (TOML spelling, file-name safe)."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = repr(value)
    else:
        text = str(value)
    return _UNSAFE.sub("_", text)


def case_label(scenario: str, settings: Sequence[Setting]) -> str:
    """``<scenario>[__key=value...]``, safe as a folder name."""
    name = _UNSAFE.sub("_", scenario)
    return CASE_SEPARATOR.join([name, *(f"{k}={format_value(v)}" for k, v in settings)])


def run_dir(out_dir: Path, case: str, seed: int) -> Path:
    """DIR/runs/<case>/seed-<k>: the run folder of one seed of one case."""
    return Path(out_dir) / RUNS_DIR / case / f"{SEED_PREFIX}{seed}"


def build_plan(
    scenarios: Sequence[str],
    seeds: int,
    out_dir: str | Path,
    *,
    vary: Sequence[tuple[str, Sequence[Scalar]]] = (),
    fixed: Sequence[Setting] = (),
    hours: float | None = None,
    data_file: str | None = None,
    noise_sd_c: float | None = None,
    start_jitter_cells: int = DEFAULT_START_JITTER_CELLS,
    prepare: Prepare | None = None,
    raw_samples: bool = True,
) -> SweepPlan:
    """Every run of ``scenarios x product(vary) x range(seeds)``, validated before anything runs.

    ``fixed`` settings apply to every run (and do not appear in labels); ``vary`` keys must
    differ from each other; ``prepare`` places every scenario in one mission area (see
    :func:`base_mission`); ``raw_samples=False`` writes the run folders without samples.csv
    and samples.nc. Launch cells are jittered at sea, on the land mask of each case's
    grid (where its data file can be read here). Raises :class:`ConfigError` naming the
    scenario and key at fault.
    """
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ConfigError(f"--seeds must be a whole number >= 1, got {seeds!r}")
    if not scenarios:
        raise ConfigError("no scenario given")
    if noise_sd_c is not None and not (math.isfinite(noise_sd_c) and noise_sd_c >= 0):
        raise ConfigError(f"--noise-sd-c must be >= 0, got {noise_sd_c}")
    keys = [k for k, _ in vary]
    if len(set(keys)) != len(keys):
        raise ConfigError(f"--vary names a key twice: {keys}")
    clash = sorted(set(keys) & {k for k, _ in fixed})
    if clash:
        raise ConfigError(f"{clash[0]} is both varied and set")
    out = Path(out_dir).expanduser().resolve()
    combos = [tuple(zip(keys, values, strict=True))
              for values in itertools.product(*(vs for _, vs in vary))]
    cases: list[Case] = []
    bases: dict[str, tuple[MissionConfig, np.ndarray | None]] = {}
    lands: dict[tuple[str, GridConfig, TruthConfig, str | None], np.ndarray | None] = {}
    for source in dict.fromkeys(scenarios):
        for combo in combos:
            try:
                base = base_mission(source, (*fixed, *combo), hours=hours, data_file=data_file,
                                    noise_sd_c=noise_sd_c, prepare=prepare)
                land = None
                if start_jitter_cells > 0:
                    where = (str(base.data_path()), base.grid, base.truth,
                             base.data.prior_until)
                    if where not in lands:
                        lands[where] = land_if_readable(base)
                    land = lands[where]
                seeded_mission(base, 0, start_jitter_cells, land)
            except ConfigError as exc:
                raise ConfigError(f"scenario {source}: {exc}") from None
            case = Case(case_label(base.name, combo), base.name, source, combo)
            if any(c.label == case.label for c in cases):
                raise ConfigError(f"two runs would share the folder {case.label!r} "
                                  "(scenarios with the same name, or values that look alike)")
            cases.append(case)
            bases[case.label] = (base, land)
    runs = []
    for seed in range(seeds):
        for case in cases:
            base, land = bases[case.label]
            mission = seeded_mission(base, seed, start_jitter_cells, land)
            runs.append(RunSpec(case.label, seed, mission, run_dir(out, case.label, seed),
                                raw_samples))
    options = {
        "seeds": seeds, "hours": hours, "data_file": data_file,
        "noise_sd_c": "auto" if noise_sd_c is None else noise_sd_c,
        "start_jitter_cells": start_jitter_cells, "vary": {k: list(v) for k, v in vary},
        "set": dict(fixed), "raw_samples": raw_samples,
    }
    return SweepPlan(out, tuple(cases), tuple(range(seeds)), tuple(runs), options)


# -- state of a run folder --------------------------------------------------------------------
FINISHED, INCOMPLETE, MISSING = "finished", "incomplete", "missing"


def run_status(path: Path) -> str:
    """``finished`` (summary.json parses as an object), ``incomplete`` or ``missing``."""
    from auvsampler.runs import SUMMARY_FILE

    if not path.is_dir() or not any(path.iterdir()):
        return MISSING
    try:
        summary = json.loads((path / SUMMARY_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return INCOMPLETE
    return FINISHED if isinstance(summary, dict) else INCOMPLETE


def written_without_samples(path: Path) -> bool:
    """Whether a finished run's folder was written without its raw samples."""
    from auvsampler.runs import SUMMARY_FILE, written_with_samples

    try:
        summary = json.loads((path / SUMMARY_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(summary, dict) and not written_with_samples(summary)


def _flatten(doc: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(doc, dict):
        out: dict[str, Any] = {}
        for k, v in doc.items():
            out.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(doc, list) and any(isinstance(v, dict) for v in doc):
        out = {}
        for i, v in enumerate(doc):
            out.update(_flatten(v, f"{prefix}[{i}]"))
        return out
    return {prefix: doc}


def config_differences(path: Path, mission: MissionConfig, limit: int = 3) -> list[str]:
    """Keys where a finished run's config.toml differs from ``mission`` (``[]``: the same run).

    The data file's path is not compared for the embedded field (it depends on where the
    package is installed on the worker). The stored file is resolved again, so a key that was
    added to the mission file since, with its default value, is not a difference.
    """
    from auvsampler.mission import mission_from_dict
    from auvsampler.runs import CONFIG_FILE

    try:
        raw = tomllib.loads((path / CONFIG_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return [f"{CONFIG_FILE} is missing or unreadable"]
    try:  # resolved again: a key added since, at its default, is no change
        stored = _flatten(tomllib.loads(mission_to_toml(mission_from_dict(raw))))
    except ConfigError:
        stored = _flatten(raw)
    wanted = _flatten(tomllib.loads(mission_to_toml(mission)))
    if mission.data.file == "embedded":
        stored.pop("data.file", None)
        wanted.pop("data.file", None)
    diffs = []
    for key in sorted(set(stored) | set(wanted)):
        if stored.get(key) != wanted.get(key):
            diffs.append(f"{key}: {stored.get(key)!r} there, {wanted.get(key)!r} now")
            if len(diffs) >= limit:
                break
    return diffs
