"""The ways a mission's vehicles move: kinematic (the fast simulator, a simulated clock) and
IMC (an actor per vehicle driving DUNE or the built-in vehicle, the vehicle's clock)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.vehicles.kinematic import (
        FieldSensor,
        InProcessCarrier,
        KinematicVehicle,
        SimClock,
    )

__all__ = [
    "FieldSensor",
    "InProcessCarrier",
    "KinematicVehicle",
    "SimClock",
]

__getattr__, __dir__ = public_names(__name__, __file__)
