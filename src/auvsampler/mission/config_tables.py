"""The tables of a mission file as validated dataclasses: ``[data]``, ``[grid]``, ``[truth]``,
``[sensor]``, ``[communication]``, ``[output]``, ``[metrics]`` and each ``[[vehicles]]`` entry,
and the error a mission file that cannot be used raises.

Each key is one field declared with :func:`~auvsampler.settings.setting`: its name, type,
default, bounds, unit and meaning, from which the file is read (:mod:`auvsampler.settings`), the
unknown keys are named and the configuration reference (``docs/configuration.md``) is written.
The whole mission (:class:`~auvsampler.mission.config.MissionConfig`) holds one of each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, ClassVar

from auvsampler.grid import MAX_SIDE_CELLS, Cell
from auvsampler.mission.lawnmower import LAWNMOWER_DEPTHS
from auvsampler.mission.sensor_faults import SensorFaults
from auvsampler.settings import ConfigError, check_settings, setting
from oceanserver import INTERPOLATIONS

__all__ = [
    "MAX_LAYERS",
    "CommunicationConfig",
    "ConfigError",
    "DataConfig",
    "GridConfig",
    "MetricsConfig",
    "OutputConfig",
    "SensorConfig",
    "TruthConfig",
    "VehicleConfig",
    "parse_utc",
]

COMM_MODES = ("none", "perfect", "link")
PRIOR_KINDS = ("model-mean", "flat")
TRUTH_SAMPLING = ("static", "evolving")
EXCURSION_SIDES = ("above", "below")
MAX_LAYERS = 40
"""Most depth layers a mission grid maps (``[grid] depths_m``)."""


class Table:
    """A settings table validated as it is made (by code or from a file)."""

    TABLE: ClassVar[str] = ""

    def __post_init__(self) -> None:
        check_settings(self, self.TABLE)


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


def parse_utc(text: str, key: str) -> float:
    """POSIX seconds of an ISO-8601 time (UTC when no offset is given)."""
    try:
        t = datetime.fromisoformat(str(text).replace("Z", "+00:00"))
    except ValueError as exc:
        raise ConfigError(f"{key} must be an ISO-8601 time, got {text!r}") from exc
    if t.tzinfo is None:
        t = t.replace(tzinfo=UTC)
    return t.timestamp()


def _text(value: Any, name: str) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{name} must be a string, got {value!r}")
    return value


def _optional_text(value: Any, name: str) -> str | None:
    """A string that may be left out, never empty."""
    if value is None:
        return None
    if not _text(value, name):
        raise ConfigError(f"{name} must be a non-empty string (or left out)")
    return value


def _time_or(word: str) -> Any:
    """A reader of ``word`` or an ISO-8601 UTC time."""
    def parse(value: Any, name: str) -> str:
        if _text(value, name) != word:
            parse_utc(value, name)
        return value
    return parse


def _optional_time(value: Any, name: str) -> str | None:
    text = _optional_text(value, name)
    if text is not None:
        parse_utc(text, name)
    return text


@dataclass(frozen=True)
class DataConfig(Table):
    """``[data]``: the ocean model the mission is planned from (the forecast)."""

    TABLE: ClassVar[str] = "data"
    file: str = setting("embedded", doc="""The ocean model: "embedded" (the shipped field) or a
        path to a SINMOD samples or CF z-level netCDF file (relative to the mission file).""")
    prior_until: str | None = setting(None, parse=_optional_time, kind="ISO-8601 time",
                                      default_doc="every step", doc="""Only the file's steps at
        or before this UTC time make the prior, the pre-mission GP estimate and every other
        pre-mission choice.""")
    interpolation: str = setting("linear", choices=INTERPOLATIONS, omit_default=True,
                                 doc="""How the file (and the truth's file) is read between
        its grid nodes, for the prior, the truth and every sample: "linear" (bilinear) or
        "cubic" (Keys' cubic convolution on the 4 x 4 nodes around a point, bilinear next to
        land). Bilinear's slope jumps at every node line, so on cells finer than the file's
        nodes its field carries a ripple along the file's grid lines that no ocean has;
        cubic's slope is continuous.""")

    def path(self, base_dir: Path | None = None) -> Path:
        return _data_path(self.file, base_dir)

    def prior_until_posix_s(self) -> float | None:
        return None if self.prior_until is None else parse_utc(self.prior_until,
                                                               "data.prior_until")


def _centre(value: Any, name: str) -> str | tuple[float, float]:
    if value == "centre":
        return "centre"
    if (isinstance(value, list | tuple) and len(value) == 2
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        lat, lon = float(value[0]), float(value[1])
        if not (-90 < lat < 90 and -180 <= lon <= 360):
            raise ConfigError(f"{name} must be [lat, lon] in degrees, got {value!r}")
        return (lat, lon)
    raise ConfigError(f'{name} must be "centre" or [lat, lon], got {value!r}')


def _layer_depths(value: Any, name: str) -> tuple[float, ...]:
    """``grid.depths_m`` checked: strictly increasing finite depths >= 0, 1 to MAX_LAYERS."""
    if (not isinstance(value, list | tuple) or not value
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise ConfigError(f"{name} must be a non-empty list of depths in metres, got "
                          f"{value!r}")
    depths = tuple(float(v) for v in value)
    if len(depths) > MAX_LAYERS:
        raise ConfigError(f"{name} has {len(depths)} layers; at most {MAX_LAYERS}")
    if not all(math.isfinite(d) and d >= 0 for d in depths):
        raise ConfigError(f"{name} must be finite depths >= 0 (metres, positive down), "
                          f"got {list(depths)}")
    if any(b <= a for a, b in zip(depths, depths[1:], strict=False)):
        raise ConfigError(f"{name} must increase strictly (shallowest first), got "
                          f"{list(depths)}")
    return depths


@dataclass(frozen=True)
class GridConfig(Table):
    """``[grid]``: the mission grid. Cell (0, 0) is the south-east corner; ix grows west, iy
    north."""

    TABLE: ClassVar[str] = "grid"
    centre: str | tuple[float, float] = setting(
        "centre", parse=_centre, kind='"centre" | [lat, lon]',
        doc="The grid's centre: the centre of the data domain, or [lat, lon] in degrees.")
    nx: int = setting(50, minimum=2, maximum=MAX_SIDE_CELLS, doc="Cells east-west.")
    ny: int = setting(50, minimum=2, maximum=MAX_SIDE_CELLS, doc="Cells south-north.")
    cell_size_m: float = setting(200.0, above=0, doc="The side of a cell.")
    depth_m: float = setting(0.5, minimum=0, default_doc="0.5, or the shallowest of depths_m",
                             doc="""The vehicles' default depth; with depths_m one of them.""")
    depths_m: tuple[float, ...] = setting((), parse=_layer_depths, kind="list of numbers",
                                          default_doc="[depth_m]", doc=f"""The depth layers
        mapped, shallowest first (strictly increasing, >= 0, at most {MAX_LAYERS}).""")

    def __post_init__(self) -> None:
        if not self.depths_m:
            object.__setattr__(self, "depths_m", (float(self.depth_m),))
        super().__post_init__()

    @property
    def centre_latlon_deg(self) -> tuple[float, float] | None:
        return None if self.centre == "centre" else self.centre  # type: ignore[return-value]


def _displacement(value: Any, name: str) -> tuple[float, float]:
    """[east, north] in metres, finite, at most 100 km each."""
    if (not isinstance(value, list | tuple) or len(value) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            or not all(math.isfinite(v) and abs(v) <= 100_000 for v in value)):
        raise ConfigError(f"{name} must be [east, north] in metres (finite, at most "
                          f"100 km each), got {value!r}")
    return (float(value[0]), float(value[1]))


@dataclass(frozen=True)
class TruthConfig(Table):
    """``[truth]``: the water the vehicles sample, and which time of it is the truth. Nothing of
    the truth reaches the prior or any pre-mission choice; a cell that is land in either file
    is land."""

    TABLE: ClassVar[str] = "truth"
    time: str = setting("last", parse=_time_or("last"), kind='"last" | ISO-8601 time',
                        doc="""The truth: the truth file's last step, or that time (clamped to
        the file's time axis).""")
    sampling: str = setting("static", choices=TRUTH_SAMPLING, doc="""\"static\": vehicles
        sample the truth at time; "evolving": the model at start + mission time (past the
        file's last step, the last step).""")
    start: str = setting("first", parse=_time_or("first"), kind='"first" | ISO-8601 time',
                         doc='With sampling = "evolving": the model time the mission starts at.')
    file: str | None = setting(None, parse=_optional_text, kind="path",
                               default_doc="the [data] file", doc="""The file of the water the
        vehicles sample (either layout, sampled on the mission grid).""")
    displace_m: tuple[float, float] = setting((0.0, 0.0), parse=_displacement,
                                              kind="[east, north]", doc="""The truth's water
        moved east and north from where its file has it (at most 100 km each): a forecast
        error.""")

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


def _excursion_threshold(value: Any, name: str) -> float | str:
    if isinstance(value, str):
        text = value.strip()
        try:
            pct = float(text[1:]) if text[:1] == "p" else math.nan
        except ValueError:
            pct = math.nan
        if not 0 < pct < 100:
            raise ConfigError(f"{name} must be a temperature in C or \"pNN\" (the truth's "
                              f"NN-th percentile, 0 < NN < 100), got {value!r}")
        return text
    from auvsampler.settings import check_number

    return check_number(value, name)


@dataclass(frozen=True)
class MetricsConfig(Table):
    """``[metrics]``: how the map is judged against the truth (the truth's features)."""

    TABLE: ClassVar[str] = "metrics"
    hotspot_fraction: float = setting(0.10, above=0, maximum=1, doc="""The warmest fraction of
        the sea cells: the hotspot, whose MAE is the hotspot MAE.""")
    front_fraction: float = setting(0.10, above=0, maximum=1, doc="""The fraction of sea cells
        of largest horizontal gradient magnitude of the truth (per layer): the front.""")
    excursion_threshold_c: float | str = setting(
        "p90", parse=_excursion_threshold, kind='number | "pNN"', unit="C", doc="""The
        temperature that bounds the excursion set, or "pNN": the truth's NN-th percentile over
        its sea cells.""")
    excursion_side: str = setting("above", choices=EXCURSION_SIDES,
                                  doc="The excursion set is the water above or below it.")


@dataclass(frozen=True)
class SensorConfig(Table):
    """``[sensor]``: how often a vehicle samples, the noise added, quality control, faults."""

    TABLE: ClassVar[str] = "sensor"
    sample_interval_s: float = setting(1.0, above=0, doc="Time between two samples.")
    noise_sd_c: float = setting(0.0, minimum=0, doc="Standard deviation of the noise added to "
                                "every sample.")
    qc: bool = setting(True, doc="QARTOD quality control of every sample (qc-and-security.md).")
    faults: SensorFaults = setting(default_factory=SensorFaults, doc="""A lying sensor: the
        [sensor.faults] keys below.""")


@dataclass(frozen=True)
class CommunicationConfig(Table):
    """``[communication]``: how vehicles share cells and destinations. With ``mode = "link"``
    each message is lost with ``loss_probability``, arrives after ``latency_s``, only within
    ``range_m``, takes ``size / bytes_per_s`` to send, and leaves only when both ends are at the
    surface, every ``surfacing_interval_s`` (0: always connected)."""

    TABLE: ClassVar[str] = "communication"
    mode: str = setting("perfect", choices=COMM_MODES, doc="""\"none\": nothing is shared;
        "perfect": everything arrives at once; "link": through the link model below.""")
    loss_probability: float = setting(0.0, minimum=0, maximum=1,
                                      doc="link: each message is lost with this probability.")
    latency_s: float = setting(0.0, minimum=0, doc="link: a message's delay.")
    range_m: float = setting(math.inf, above=0, allow_inf=True,
                             doc="link: messages reach only vehicles this close.")
    bytes_per_s: float = setting(math.inf, above=0, allow_inf=True, unit="bytes/s",
                                 doc="link: a message takes its size / bytes_per_s to send.")
    surfacing_interval_s: float = setting(0.0, minimum=0, doc="""link: messages leave only at
        multiples of this (0: always).""")
    bytes_per_cell: int = setting(8, minimum=1, unit="bytes",
                                  doc="link: the size of one shared cell.")
    relay: bool = setting(True, doc="""Forward other vehicles' cells to peers that lack them,
        so cells reach vehicles out of their source's range through others.""")
    relay_after_periods: float = setting(3.0, above=0, unit="share periods", doc="""... once
        held this many share periods (plus latency_s).""")
    fleet_key: str | None = setting(None, repr=False, written=False, kind="string",
                                    doc="""The fleet key that tags and checks sharing messages
        (qc-and-security.md); never written to the resolved config.""")
    fleet_key_file: str | None = setting(None, kind="path",
                                         doc="A file holding the fleet key (read at start).")

    def key_bytes(self) -> bytes | None:
        return None if self.fleet_key is None else self.fleet_key.encode("utf-8")


@dataclass(frozen=True)
class OutputConfig(Table):
    """``[output]``: how often metrics, GP snapshots and tracks are recorded."""

    TABLE: ClassVar[str] = "output"
    metrics_interval_s: float = setting(600.0, above=0, doc="Mission time between metrics.")
    snapshot_interval_s: float = setting(1800.0, above=0,
                                         doc="Mission time between map snapshots.")
    track_interval_s: float = setting(10.0, above=0, doc="Mission time between track points.")


def _vehicle_name(value: Any, name: str) -> str:
    text = _text(value, name)
    if (not text or any(c.isspace() for c in text) or not text.isascii()
            or any(c in text for c in ",:=/")):
        raise ConfigError(f"{name} must be a non-empty ASCII name without spaces or "
                          f"',', ':', '=', '/' (it names the vehicle over IMC), got {text!r}")
    return text


@dataclass(frozen=True)
class VehicleConfig(Table):
    """One ``[[vehicles]]`` entry."""

    TABLE: ClassVar[str] = "vehicles"
    name: str = setting(parse=_vehicle_name, kind="string",
                        doc="The vehicle's name (ASCII, no spaces; it names it over IMC).")
    start_cell: Cell = setting(doc="The launch cell.")
    speed_m_s: float = setting(1.6, above=0, maximum=10, doc="Speed through the water.")
    depth_m: float = setting(0.5, minimum=0, default_doc="[grid] depth_m",
                             doc="Start and hold depth.")
    max_pitch_deg: float = setting(15.0, above=0, maximum=45, doc="""Climbs and dives at most
        speed_m_s * sin(max_pitch_deg).""")
    start_time_s: float = setting(0.0, minimum=0, doc="Mission time the vehicle starts at.")
    first_waypoint: Cell | None = setting(None, default_doc="the planner's",
                                          doc="The first waypoint.")
    preplanned: str | None = setting(None, choices=("lawnmower",), doc="""A route planned
        before the mission instead of the planner.""")
    lawnmower_depth: str = setting("layer", choices=LAWNMOWER_DEPTHS, omit_default=True,
                                   doc="""With preplanned: "layer" holds depth_m, "yoyo"
        flies every leg a yo-yo over the grid's layers.""")
    planner_overrides: dict[str, Any] = setting(default_factory=dict, key="planner",
                                                default_doc="{}", doc="""[planner] keys of
        this vehicle's own, merged over the mission's.""")


def _prior(value: Any, name: str) -> str:
    """``prior = "model-mean"`` or, as older files write it, ``[prior] kind = ...``."""
    if isinstance(value, dict):
        unknown = [k for k in value if k != "kind"]
        if unknown:
            from auvsampler.settings import unknown_keys_error

            raise unknown_keys_error(name, unknown, frozenset({"kind"}))
        value, name = value.get("kind", "model-mean"), f"{name}.kind"
    if value not in PRIOR_KINDS:
        raise ConfigError(f"{name} must be one of {', '.join(PRIOR_KINDS)}, got {value!r}")
    return str(value)


@dataclass(frozen=True)
class HeaderConfig(Table):
    """The top-level keys of a mission file (its tables and ``[[vehicles]]`` aside)."""

    name: str = setting("mission", default_doc="the file's name", doc="The mission's name.")
    description: str = setting("", doc="What the mission is for.")
    seed: int = setting(0, minimum=0, doc="""The random seed: sensor noise and link losses (it
        changes nothing in a mission without either).""")
    duration_h: float = setting(13.0, above=0, doc="The mission's length.")
    prior: str = setting("model-mean", parse=_prior, kind=" | ".join(f'"{k}"' for k in PRIOR_KINDS),
                         doc="""The prior mean: the mean of the file's time steps, or flat (the
        mean of the sea cells).""")
