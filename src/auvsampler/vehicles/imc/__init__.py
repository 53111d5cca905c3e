"""One vehicle's mission over IMC: the actor, its ocean-server sampler, timing, log and resume."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.vehicles.imc.carrier import ImcCarrier
    from auvsampler.vehicles.imc.ocean import OceanSampler
    from auvsampler.vehicles.imc.ports import OceanServerSensor, VehicleClock
    from auvsampler.vehicles.imc.timing import MissionClock, SampleTimer
    from auvsampler.vehicles.imc.vehicle import ImcVehicle

__all__ = [
    "ImcCarrier",
    "ImcVehicle",
    "MissionClock",
    "OceanSampler",
    "OceanServerSensor",
    "SampleTimer",
    "VehicleClock",
]

__getattr__, __dir__ = public_names(__name__, __file__)
