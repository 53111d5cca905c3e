"""Missions driven in process: the fast simulator (the mission runner with kinematic vehicles,
the field in process and a simulated clock) and the replay of an actor's logged mission."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.drive.simulated import run_mission

__all__ = ["run_mission"]

__getattr__, __dir__ = public_names(__name__, __file__)
