"""The tables of a mission file as validated dataclasses: ``[data]``, ``[grid]``, ``[truth]``,
``[sensor]``, ``[communication]``, ``[output]``, ``[metrics]`` and each ``[[vehicles]]`` entry,
and the error a mission file that cannot be used raises.

The whole mission (:class:`~auvsampler.mission.config.MissionConfig`) holds one of each; the
tables are read from TOML by :mod:`auvsampler.mission.table_parse`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from auvsampler.grid import Cell
from auvsampler.mission.sensor_faults import SensorFaults


class ConfigError(ValueError):
    """A mission file that cannot be used; the message names the file and the key."""


def _data_path(file: str, base_dir: Path | None) -> Path:
    """A data file's path: ``"embedded"`` is the shipped field; relative paths are taken from
    the mission file's folder."""
    from auvsampler import default_data_file

    if file == "embedded":
        return default_data_file()
    p = Path(file).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    return p


@dataclass(frozen=True)
class DataConfig:
    """``[data]``: the ocean model the mission is planned from (the forecast).
    ``file = "embedded"`` is the shipped default.

    ``prior_until``: an ISO-8601 UTC time; only the file's steps at or before it make the
    prior, the pre-mission GP estimate and every other pre-mission choice (None: every step).
    """

    file: str = "embedded"
    prior_until: str | None = None

    def path(self, base_dir: Path | None = None) -> Path:
        return _data_path(self.file, base_dir)

    def prior_until_posix_s(self) -> float | None:
        return None if self.prior_until is None else parse_utc(self.prior_until,
                                                               "data.prior_until")


MAX_LAYERS = 40
"""Most depth layers a mission grid maps (``[grid] depths_m``)."""


@dataclass(frozen=True)
class GridConfig:
    """``[grid]``: the mission grid; ``centre`` is ``"centre"`` (of the data) or [lat, lon].

    ``depths_m`` are the depth layers mapped (metres, shallowest first); left empty it is the
    one layer ``(depth_m,)``. ``depth_m`` is one of them: the vehicles' default depth.
    """

    centre: str | tuple[float, float] = "centre"
    nx: int = 50
    ny: int = 50
    cell_size_m: float = 200.0
    depth_m: float = 0.5
    depths_m: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not self.depths_m:
            object.__setattr__(self, "depths_m", (float(self.depth_m),))

    @property
    def centre_latlon_deg(self) -> tuple[float, float] | None:
        return None if self.centre == "centre" else self.centre  # type: ignore[return-value]


@dataclass(frozen=True)
class TruthConfig:
    """``[truth]``: the water the vehicles sample, and which time of it is the truth.

    ``file``: the file of that water (either layout, sampled on the mission grid); None: the
    ``[data]`` file itself. ``displace_m``: the truth's water moved (east, north) metres from
    where its file has it. Nothing of the truth reaches the prior or any pre-mission choice;
    a cell that is land in either file is land.

    ``time`` is ``"last"`` (the truth file's last step) or an ISO-8601 UTC time. ``sampling``
    is ``"static"`` (vehicles sample the truth field at ``time``) or ``"evolving"`` (they sample
    the model at ``start + mission time``; past the file's last step it holds the last step).
    """

    time: str = "last"
    sampling: str = "static"
    start: str = "first"
    file: str | None = None
    displace_m: tuple[float, float] = (0.0, 0.0)

    def time_posix_s(self) -> float | None:
        return None if self.time == "last" else parse_utc(self.time, "truth.time")

    def start_posix_s(self) -> float | None:
        return None if self.start == "first" else parse_utc(self.start, "truth.start")

    def path(self, base_dir: Path | None = None) -> Path | None:
        """The truth file's path; None when the truth is the ``[data]`` file."""
        return None if self.file is None else _data_path(self.file, base_dir)

    @property
    def displaced(self) -> bool:
        return self.displace_m != (0.0, 0.0)


@dataclass(frozen=True)
class MetricsConfig:
    """``[metrics]``: how the map is judged against the truth (the truth's features).

    ``hotspot_fraction``: the warmest fraction of the sea cells whose MAE is the hotspot MAE.
    ``front_fraction``: the fraction of sea cells of largest horizontal gradient magnitude of
    the truth (per layer) that are its front. ``excursion_threshold_c``: the temperature that
    bounds the excursion set, a number (C) or ``"pNN"`` (the truth's NN-th percentile over its
    sea cells); ``excursion_side``: the set is the water ``"above"`` or ``"below"`` it.
    """

    hotspot_fraction: float = 0.10
    front_fraction: float = 0.10
    excursion_threshold_c: float | str = "p90"
    excursion_side: str = "above"


@dataclass(frozen=True)
class SensorConfig:
    """``[sensor]``: how often a vehicle samples and the noise added to each sample; ``qc``:
    QARTOD quality control of every sample (``agent/qc.py``); ``faults``: a lying sensor
    (``mission/sensor_faults.py``)."""

    sample_interval_s: float = 1.0
    noise_sd_c: float = 0.0
    qc: bool = True
    faults: SensorFaults = field(default_factory=SensorFaults)


@dataclass(frozen=True)
class CommunicationConfig:
    """``[communication]``: how vehicles share cells and destinations.

    ``mode = "none"``: nothing is shared. ``"perfect"``: everything arrives at once.
    ``"link"``: each message is lost with ``loss_probability``, arrives after ``latency_s``, only
    within ``range_m``, takes ``size / bytes_per_s`` to send, and only when both ends are at the
    surface, which happens every ``surfacing_interval_s`` (0: always connected).

    ``relay``: a vehicle also forwards the cells of other vehicles it holds to a peer that lacks
    them, once it has held them ``relay_after_periods`` share periods (plus the latency), so
    cells reach vehicles out of their source's range through others.
    """

    mode: str = "perfect"
    loss_probability: float = 0.0
    latency_s: float = 0.0
    range_m: float = math.inf
    bytes_per_s: float = math.inf
    surfacing_interval_s: float = 0.0
    bytes_per_cell: int = 8
    relay: bool = True
    relay_after_periods: float = 3.0
    fleet_key: str | None = field(default=None, repr=False)
    """The fleet key that tags and checks sharing messages (``imc/share_mac.py``); read from
    ``fleet_key_file`` when that is given. Never written to the resolved config."""
    fleet_key_file: str | None = None

    def key_bytes(self) -> bytes | None:
        return None if self.fleet_key is None else self.fleet_key.encode("utf-8")


@dataclass(frozen=True)
class OutputConfig:
    """``[output]``: how often metrics and GP snapshots are recorded (simulated seconds)."""

    metrics_interval_s: float = 600.0
    snapshot_interval_s: float = 1800.0
    track_interval_s: float = 10.0


@dataclass(frozen=True)
class VehicleConfig:
    """One ``[[vehicles]]`` entry."""

    name: str
    start_cell: Cell
    speed_m_s: float = 1.6
    depth_m: float = 0.5
    first_waypoint: Cell | None = None
    planner_overrides: dict[str, Any] = field(default_factory=dict)
    start_time_s: float = 0.0
    preplanned: str | None = None
    lawnmower_depth: str = "layer"
    """A lawnmower's depth plan: "layer" (hold ``depth_m``) or "yoyo" (every leg a yo-yo over
    the grid's layers)."""
    max_pitch_deg: float = 15.0
    """Pitch limit while changing depth: vertical speed <= speed_m_s * sin(max_pitch_deg)."""


def parse_utc(text: str, key: str) -> float:
    """POSIX seconds of an ISO-8601 time (UTC when no offset is given)."""
    try:
        t = datetime.fromisoformat(str(text).replace("Z", "+00:00"))
    except ValueError as exc:
        raise ConfigError(f"{key} must be an ISO-8601 time, got {text!r}") from exc
    if t.tzinfo is None:
        t = t.replace(tzinfo=UTC)
    return t.timestamp()
