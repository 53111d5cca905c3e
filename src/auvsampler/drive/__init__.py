"""Missions driven end to end: the fast simulator and the IMC actor, each a mission runner
given its vehicles, sensor, clock and carrier."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.drive.actor import MissionActor
    from auvsampler.drive.actor_memory import fix_mmap_threshold
    from auvsampler.drive.actor_settings import ActorSettings, actor_system_name, log_file
    from auvsampler.drive.simulated import run_mission

__all__ = [
    "ActorSettings",
    "MissionActor",
    "actor_system_name",
    "fix_mmap_threshold",
    "log_file",
    "run_mission",
]

__getattr__, __dir__ = public_names(__name__, __file__)
