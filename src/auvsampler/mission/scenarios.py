"""Built-in scenarios, addressed by name, and scenario files, addressed by path."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from auvsampler.mission.config import ConfigError, MissionConfig
from auvsampler.mission.config_parse import load_mission

BASELINES = ("lawnmower", "one-vehicle", "no-comms")
THESIS = tuple(f"thesis-sim{k:02d}" for k in range(1, 13))


def _scenario_dir() -> Path:
    return Path(str(files("auvsampler") / "scenarios"))


def scenario_names() -> list[str]:
    """Every built-in scenario: ``default``, the thesis's twelve, then the baselines."""
    present = {p.stem for p in _scenario_dir().glob("*.toml")}
    order = ["default", *THESIS, *BASELINES]
    return [n for n in order if n in present] + sorted(present - set(order))


def scenario_path(name: str) -> Path:
    """The TOML file of a built-in scenario."""
    path = _scenario_dir() / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(
            f"no built-in scenario {name!r} and no such file; built-in: "
            + ", ".join(scenario_names())
        )
    return path


def load_scenario(name_or_path: str) -> MissionConfig:
    """A built-in scenario by name, or a mission file by path."""
    candidate = Path(name_or_path).expanduser()
    if candidate.suffix == ".toml" or candidate.is_file() or "/" in name_or_path:
        return load_mission(candidate)
    return load_mission(scenario_path(name_or_path))


def seed_matters(mission: MissionConfig) -> bool:
    """Whether the seed changes the run: only sensor noise and a lossy link draw random numbers
    (planners and launch cells are deterministic)."""
    comm = mission.communication
    return mission.sensor.noise_sd_c > 0 or (comm.mode == "link" and comm.loss_probability > 0)
