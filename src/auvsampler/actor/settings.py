"""How an IMC actor runs and what it is called: its settings (the command line's options), its
IMC system name, the files it keeps in its run folder and its link configuration."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from auvsampler.imc import DATA_LSF, LOG_FOLDER_PREFIX, LinkConfig
from auvsampler.mission import MissionConfig

LSF_RECEIVED = (
    "Announce", "Heartbeat", "EntityList", "EstimatedState", "FollowRefState", "VehicleState",
    "PlanControl", "PlanControlState", "PathControlState", "GpsFix", "HistoricData",
    "LogBookEntry",
)
"""Received messages kept in the LSF log (DUNE's high-rate sensor traffic is left out)."""
LSF_MESSAGES = (
    *LSF_RECEIVED, "LoggingControl", "FollowReference", "PlanSpecification", "PlanManeuver",
    "PlanStatistics", "Reference", "DesiredZ", "DesiredSpeed", "HistoricSample", "HistoricEvent",
    "Temperature",
)
"""Every message type an actor's LSF log may hold: what it sends and keeps of what it receives,
with the messages carried inside them. Its IMC.xml must match imcpy for all of them."""


def actor_system_name(vehicle: str) -> str:
    """The IMC system name of a vehicle's actor."""
    return f"auvsampler-{vehicle}"


def log_file(out_dir: Path, vehicle: str) -> Path:
    """Where a vehicle's actor keeps its log in its run folder."""
    return Path(out_dir) / f"agent-{vehicle}.log"


@dataclass
class ActorSettings:
    """How one actor runs (the command line's options)."""

    mission: MissionConfig
    vehicle: str
    out_dir: Path
    ocean_host: str = "127.0.0.1"
    ocean_port: int = 28813
    peers: tuple[str, ...] | None = None
    """Peer vehicle names; None: every other vehicle of the mission."""
    place: bool = False
    duration_s: float | None = None
    """Mission duration in vehicle seconds; None: the mission's (or the resumed log's)."""
    start_posix_s: float | None = None
    """Vehicle time (POSIX s) the mission clock counts from, so that actors given one start
    begin together: one ready earlier waits for it, one ready later begins at the mission time
    it is then. None: when the vehicle is ready."""
    resume: bool = False
    lsf: bool = True
    followref_timeout_s: float = 30.0
    """FollowReference timeout in vehicle seconds (at least min_timeout_wall_s of wall time)."""
    min_timeout_wall_s: float = 30.0
    """Wall seconds a vehicle waits for References however fast its clock runs: long enough for
    an actor killed and started again with --resume to hear the vehicle's announce (DUNE's
    come every 10 s) and rebuild its model before the vehicle gives up the plan."""
    share_period_s: float = 5.0
    """Vehicle seconds between state messages to each peer (longer on thin links)."""
    resend_after_s: float = 30.0
    peer_silence_s: float = 60.0
    ocean_timeout_s: float = 2.0
    restart_delay_s: float = 1.0
    place_tolerance_m: float = 10.0
    place_timeout_s: float = 60.0
    tick_s: float = 0.05
    status_period_s: float = 10.0
    """Wall seconds between status records in the log."""


def lsf_folder(settings: ActorSettings) -> Path:
    """The log folder of the actor's IMC traffic (``imc-VEHICLE``): a new one for each
    resume (``imc-VEHICLE-resumeK``)."""
    out = Path(settings.out_dir)
    base = f"{LOG_FOLDER_PREFIX}{settings.vehicle}"
    if not settings.resume:
        return out / base
    k = 1
    while (out / f"{base}-resume{k}").exists():
        k += 1
    return out / f"{base}-resume{k}"


def vehicle_log_folders(out_dir: Path, vehicle: str) -> list[Path]:
    """The log folders a vehicle's actor left in its run folder, the first one first."""
    base = f"{LOG_FOLDER_PREFIX}{vehicle}"
    resumes = [p for p in Path(out_dir).glob(f"{base}-resume*")
               if p.is_dir() and p.name[len(base) + len("-resume"):].isdigit()]
    first = Path(out_dir) / base
    return ([first] if first.is_dir() else []) + sorted(
        resumes, key=lambda p: int(p.name[len(base) + len("-resume"):]))


def actor_link_config(settings: ActorSettings, link: LinkConfig | None = None) -> LinkConfig:
    """The actor's link configuration: ``link`` (default: the actor's system name on loopback)
    with the LSF log the settings ask for (Data.lsf in :func:`lsf_folder`, gzipped at close),
    keeping :data:`LSF_RECEIVED` of what it receives."""
    link = link if link is not None else LinkConfig(actor_system_name(settings.vehicle))
    if settings.lsf and link.lsf_path is None:
        link = replace(link, lsf_path=str(lsf_folder(settings) / DATA_LSF),
                       lsf_compress_at_close=True)
    if link.lsf_received is None:
        link = replace(link, lsf_received=LSF_RECEIVED)
    return link
