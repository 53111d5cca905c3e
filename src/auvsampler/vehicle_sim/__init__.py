"""The built-in vehicle that stands in for DUNE (`auvsampler vehicle-sim`): a LAUV over IMC that
announces itself, reports its position and runs FollowReference plans (vehicle, plan,
followref), on kinematics of straight legs, loiters and a pitch-limited depth change on a clock
running K times faster than the wall clock (kinematics)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvsampler.surface import public_names

if TYPE_CHECKING:
    from auvsampler.vehicle_sim.kinematics import VehicleLimits
    from auvsampler.vehicle_sim.vehicle import (
        DUNE_DEFAULT_POSITION_DEG,
        VehicleSim,
        VehicleSimConfig,
    )

__all__ = ["DUNE_DEFAULT_POSITION_DEG", "VehicleLimits", "VehicleSim", "VehicleSimConfig"]

__getattr__, __dir__ = public_names(__name__, __file__)
