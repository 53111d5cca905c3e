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

import copy
import itertools
import math
import re
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from auvsampler.config import ConfigError, GridConfig, MissionConfig, mission_to_toml
from auvsampler.sim.scenarios import load_scenario

DEFAULT_NOISE_SD_C = 0.005
DEFAULT_START_JITTER_CELLS = 2
RUNS_DIR = "runs"
SEED_PREFIX = "seed-"
CASE_SEPARATOR = "__"

Scalar = bool | int | float | str
Setting = tuple[str, Scalar]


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
    parts, current, quoted = [], [], False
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


# -- missions -------------------------------------------------------------------------------
def jitter_start_cells(mission: MissionConfig, seed: int, radius_cells: int,
                       land: np.ndarray | None = None) -> MissionConfig:
    """Move every vehicle's launch cell to a seeded cell within ``r`` cells in x and y.

    The new cell is drawn uniformly from the grid cells of the (2r+1) x (2r+1) square around
    the scenario's cell (only its sea cells when ``land``, an ``(nx, ny)`` mask, is given), by
    ``numpy.random.default_rng((seed, i))`` for vehicle ``i``: two scenarios that launch from
    the same cells get the same launch cells for the same seed. Without land in the square the
    draw is the same with and without the mask.
    """
    if radius_cells < 0:
        raise ConfigError(f"start jitter must be >= 0 cells, got {radius_cells}")
    if radius_cells == 0:
        return mission
    raw = copy.deepcopy(mission.raw)
    raw_vehicles = raw.get("vehicles") if isinstance(raw.get("vehicles"), list) else None
    vehicles = []
    for i, v in enumerate(mission.vehicles):
        ix0, iy0 = v.start_cell
        if land is not None and land[ix0, iy0]:
            raise ConfigError(f"vehicle {v.name!r} starts on land at cell {[ix0, iy0]}")
        xs = np.arange(max(0, ix0 - radius_cells), min(mission.grid.nx, ix0 + radius_cells + 1))
        ys = np.arange(max(0, iy0 - radius_cells), min(mission.grid.ny, iy0 + radius_cells + 1))
        cells = [(int(x), int(y)) for x in xs for y in ys if land is None or not land[x, y]]
        cell = cells[int(np.random.default_rng((seed, i)).integers(len(cells)))]
        vehicles.append(replace(v, start_cell=cell))
        if raw_vehicles is not None and i < len(raw_vehicles):
            raw_vehicles[i]["start_cell"] = list(cell)
    return replace(mission, vehicles=tuple(vehicles), raw=raw)


def grid_land(path: Path, g: GridConfig) -> np.ndarray:
    """The ``(nx, ny)`` land mask of a mission grid on a data file (True: land)."""
    from auvsampler.premission import mission_grid
    from oceanserver.sinmod import SinmodField

    try:
        data = SinmodField.open(path)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read the data file {path}: {exc}") from None
    return mission_grid(data, g.nx, g.ny, g.cell_size_m, g.centre_latlon_deg, g.depth_m).land


Prepare = Callable[[MissionConfig], MissionConfig]


def base_mission(
    source: str,
    settings: Sequence[Setting] = (),
    *,
    hours: float | None = None,
    data_file: str | None = None,
    noise_sd_c: float | None = None,
    prepare: Prepare | None = None,
) -> MissionConfig:
    """A run's mission before its seed: scenario, overrides, noise, settings, ``prepare``.

    ``noise_sd_c=None`` adds :data:`DEFAULT_NOISE_SD_C` only where the scenario has no sensor
    noise; a number sets it for every scenario (0 turns noise off). ``settings`` come after the
    noise, so varying ``sensor.noise_sd_c`` wins. ``prepare`` places the result in a mission
    area (data file, grid centre, launch cells) on its final grid.
    """
    mission = load_scenario(source).with_overrides(data_file=data_file, duration_h=hours)
    if noise_sd_c is None:
        if mission.sensor.noise_sd_c == 0:
            mission = mission.with_setting("sensor.noise_sd_c", DEFAULT_NOISE_SD_C)
    else:
        mission = mission.with_setting("sensor.noise_sd_c", float(noise_sd_c))
    for key, value in settings:
        mission = mission.with_setting(key, value)
    return mission if prepare is None else prepare(mission)


def seeded_mission(base: MissionConfig, seed: int,
                   start_jitter_cells: int = DEFAULT_START_JITTER_CELLS,
                   land: np.ndarray | None = None) -> MissionConfig:
    """Seed ``seed`` of a base mission: the seed set, the launch cells jittered."""
    return jitter_start_cells(base.with_overrides(seed=seed), seed, start_jitter_cells, land)


def build_mission(
    source: str,
    seed: int,
    settings: Sequence[Setting] = (),
    *,
    hours: float | None = None,
    data_file: str | None = None,
    noise_sd_c: float | None = None,
    start_jitter_cells: int = DEFAULT_START_JITTER_CELLS,
    prepare: Prepare | None = None,
    land: np.ndarray | None = None,
) -> MissionConfig:
    """The mission of one run (:func:`base_mission`, then :func:`seeded_mission`)."""
    base = base_mission(source, settings, hours=hours, data_file=data_file,
                        noise_sd_c=noise_sd_c, prepare=prepare)
    return seeded_mission(base, seed, start_jitter_cells, land)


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
) -> SweepPlan:
    """Every run of ``scenarios x product(vary) x range(seeds)``, validated before anything runs.

    ``fixed`` settings apply to every run (and do not appear in labels); ``vary`` keys must
    differ from each other; ``prepare`` places every scenario in one mission area (see
    :func:`base_mission`). Launch cells are jittered at sea, on the land mask of each case's
    grid. Raises :class:`ConfigError` naming the scenario and key at fault.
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
    lands: dict[tuple[str, Any], np.ndarray] = {}
    for source in dict.fromkeys(scenarios):
        for combo in combos:
            try:
                base = base_mission(source, (*fixed, *combo), hours=hours, data_file=data_file,
                                    noise_sd_c=noise_sd_c, prepare=prepare)
                land = None
                if start_jitter_cells > 0:
                    where = (str(base.data_path()), base.grid)
                    if where not in lands:
                        lands[where] = grid_land(base.data_path(), base.grid)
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
            runs.append(RunSpec(case.label, seed, mission, run_dir(out, case.label, seed)))
    options = {
        "seeds": seeds, "hours": hours, "data_file": data_file,
        "noise_sd_c": "auto" if noise_sd_c is None else noise_sd_c,
        "start_jitter_cells": start_jitter_cells, "vary": {k: list(v) for k, v in vary},
        "set": dict(fixed),
    }
    return SweepPlan(out, tuple(cases), tuple(range(seeds)), tuple(runs), options)


# -- state of a run folder --------------------------------------------------------------------
FINISHED, INCOMPLETE, MISSING = "finished", "incomplete", "missing"


def run_status(path: Path) -> str:
    """``finished`` (summary.json parses as an object), ``incomplete`` or ``missing``."""
    from auvsampler.analysis.runfolder import SUMMARY_FILE

    if not path.is_dir() or not any(path.iterdir()):
        return MISSING
    try:
        import json

        summary = json.loads((path / SUMMARY_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return INCOMPLETE
    return FINISHED if isinstance(summary, dict) else INCOMPLETE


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
    package is installed on the worker).
    """
    from auvsampler.analysis.runfolder import CONFIG_FILE

    try:
        stored = _flatten(tomllib.loads((path / CONFIG_FILE).read_text(encoding="utf-8")))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return [f"{CONFIG_FILE} is missing or unreadable"]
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
