"""How an IMC actor runs and what it is called: its settings (the command line's options), its
IMC system name, the files it keeps in its run folder and its link configuration."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from auvsampler.imc.link_config import LinkConfig
from auvsampler.mission.config import MissionConfig

LSF_RECEIVED = (
    "Announce", "Heartbeat", "EntityList", "EstimatedState", "FollowRefState", "VehicleState",
    "PlanControl", "PlanControlState", "PathControlState", "GpsFix", "HistoricData",
    "LogBookEntry",
)
"""Received messages kept in the LSF log (DUNE's high-rate sensor traffic is left out)."""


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
    min_timeout_wall_s: float = 10.0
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


def lsf_file(settings: ActorSettings) -> Path:
    """Where the actor logs its IMC traffic: a new file for each resume."""
    out = Path(settings.out_dir)
    base = f"imc-{settings.vehicle}"
    if not settings.resume:
        return out / f"{base}.lsf"
    k = 1
    while (out / f"{base}-resume{k}.lsf").exists():
        k += 1
    return out / f"{base}-resume{k}.lsf"


def actor_link_config(settings: ActorSettings, link: LinkConfig | None = None) -> LinkConfig:
    """The actor's link configuration: ``link`` (default: the actor's system name on loopback)
    with the LSF log the settings ask for, keeping :data:`LSF_RECEIVED` of what it receives."""
    link = link if link is not None else LinkConfig(actor_system_name(settings.vehicle))
    if settings.lsf and link.lsf_path is None:
        link = replace(link, lsf_path=str(lsf_file(settings)))
    if link.lsf_received is None:
        link = replace(link, lsf_received=LSF_RECEIVED)
    return link
