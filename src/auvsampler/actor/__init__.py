"""`auvsampler run`: one vehicle's mission over IMC, the mission runner given the IMC vehicle,
the ocean server's sensor, the vehicle's clock and HistoricData to peers: its settings (options,
names, files), its start (the waits, the schedule), its inputs (the link, reports to the
worker), its records (run folder, log, resume, the end's files), its control (finish, abort,
signals) and the allocator setting of its process (memory)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.actor.memory import fix_mmap_threshold
    from auvsampler.actor.mission_actor import MissionActor
    from auvsampler.actor.settings import ActorSettings, actor_system_name, log_file

__all__ = [
    "ActorSettings",
    "MissionActor",
    "actor_system_name",
    "fix_mmap_threshold",
    "log_file",
]

__getattr__, __dir__ = public_names(__name__, __file__)
