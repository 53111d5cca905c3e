"""Laying a mission out in a child process, so the caller never loads the netCDF libraries.

A vehicle's actor needs the mission's grid, prior, truth and model settings, and of the ocean
file only its time axis: the ocean server answers its samples. Decoding the file takes netCDF4,
HDF5 and the file's arrays (some 15 MB that would stay resident for the whole mission);
:func:`open_mission_apart` does it in a child process (:mod:`auvsampler.child_call`) and returns the
same :class:`~auvsampler.mission.assembly.MissionSetup` with the field replaced by its
:class:`FieldTimes`. Errors of the mission (a vehicle on land, a bad file) are raised here as
:func:`~auvsampler.mission.assembly.open_mission` raises them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from auvsampler.child_call import call_apart
from auvsampler.mission.assembly import MissionSetup, open_mission
from auvsampler.mission.config import MissionConfig


@dataclass(frozen=True)
class FieldTimes:
    """What a mission keeps of its ocean file once laid out: the time axis (POSIX s)."""

    time_posix_s: np.ndarray

    def close(self) -> None:
        """Nothing is held open."""


def _open_light(mission: MissionConfig, duration_s: float | None) -> MissionSetup:
    setup = open_mission(mission, duration_s)
    times = FieldTimes(np.array(setup.field.time_posix_s, float))
    setup.field.close()
    return replace(setup, field=times)


def open_mission_apart(mission: MissionConfig, duration_s: float | None = None
                       ) -> MissionSetup:
    """:func:`~auvsampler.mission.assembly.open_mission` in a child process; the setup's
    ``field`` is the file's :class:`FieldTimes`."""
    return call_apart(_open_light, mission, duration_s,
                      what=f"laying out mission {mission.name!r}")
