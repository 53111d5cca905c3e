"""The start of an IMC actor's mission: waiting for its vehicle (as long as it takes), placing a
simulated vehicle, learning the vehicle's clock rate, and where the mission clock, the metrics,
the snapshots and the samples begin, for a fresh mission or one resumed from its log."""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from auvsampler.grid import Cell
from auvsampler.imc import VehicleLink, distance_m
from auvsampler.mission import MissionSetup, VehicleSettings
from auvsampler.runs import ResumeState
from auvsampler.vehicles.imc import ImcVehicle, MissionClock, SampleTimer

logger = logging.getLogger("auvsampler.actor")


async def wait_for_vehicle(link: VehicleLink, name: str,
                           finish_requested: Callable[[], bool]) -> bool:
    """Wait (as long as it takes) for the vehicle; False when finishing was asked first."""
    t_log = time.monotonic() - 12.0  # the first note after 3 s, then every 15 s
    while not link.connected:
        if finish_requested():
            return False
        if time.monotonic() - t_log > 15.0:
            logger.warning(
                "%s: waiting for vehicle %r; listening on %s, IMC port %s, discovery port "
                "%s: start DUNE's %s (./dune -c %s -p Simulation) or `auvsampler "
                "vehicle-sim --name %s`", link.system_name, name, link.config.host,
                link.imc_port, link.discovery_port, name, name, name)
            t_log = time.monotonic()
        await asyncio.sleep(0.05)
    logger.info("%s: vehicle %s found", link.system_name, name)
    return True


async def place_vehicle(vehicle: ImcVehicle, setup: MissionSetup, start_cell: Cell,
                        resumed: bool) -> None:
    """Place a simulated vehicle at its start cell (a resumed one back where it was, if it
    moved far meanwhile)."""
    if not resumed:
        lat, lon = setup.grid.cell_centre_latlon(start_cell)
        await vehicle.place_at(lat, lon)
    else:
        await vehicle.place_back_if_moved()


async def wait_clock_rate(link: VehicleLink) -> None:
    """Wait up to 5 s for the vehicle's clock rate (real time is assumed without it)."""
    try:
        await link.wait_until(lambda: link.vehicle_clock_rate is not None, 5.0,
                              what="vehicle clock rate")
    except TimeoutError:
        logger.warning("%s: cannot tell the vehicle's clock rate; assuming real time",
                       link.system_name)


LISTEN_BEFORE_DRIVING_S = 1.5
"""Wall seconds an actor listens after it first announces itself before it moves the vehicle:
another actor of the same vehicle answers its Announce at once (see ``ActorLink``). One that
has listened this long without hearing another is the vehicle's actor from then on."""


async def vehicle_ready(link: VehicleLink, vehicle: ImcVehicle, setup: MissionSetup,
                        start_cell: Cell, *, place: bool, resumed: bool,
                        finish_requested: Callable[[], bool],
                        listen_until: Callable[[], float] = lambda: 0.0) -> bool:
    """Wait for the vehicle, and until ``listen_until()`` (monotonic seconds), place it (with
    ``place``) and learn its clock rate; False when finishing was asked first (also by another
    actor of the vehicle heard meanwhile)."""
    if not await wait_for_vehicle(link, vehicle.name, finish_requested):
        return False
    while time.monotonic() < listen_until():
        if finish_requested():
            return False
        await asyncio.sleep(0.05)
    if place:
        await place_vehicle(vehicle, setup, start_cell, resumed)
    await wait_clock_rate(link)
    return not finish_requested()


@dataclass(frozen=True)
class GridReach:
    """How far a vehicle outside the mission grid is from it, and whether it can get there."""

    distance_m: float
    """From the vehicle to the nearest point of the grid (approximately: its centre's distance
    less half the grid's diagonal)."""
    budget_m: float
    """What the vehicle can travel in the mission time left."""

    @property
    def reachable(self) -> bool:
        return self.distance_m < self.budget_m


def grid_reach(setup: MissionSetup, lat_deg: float, lon_deg: float, speed_m_s: float,
               time_left_s: float) -> GridReach | None:
    """None when the vehicle is in the mission grid; else how far away it is."""
    grid = setup.grid
    if grid.cell_of_latlon(lat_deg, lon_deg) is not None:
        return None
    half_diagonal_m = 0.5 * math.hypot(grid.nx, grid.ny) * grid.cell_size_m
    to_centre_m = distance_m(lat_deg, lon_deg, grid.centre_lat_deg, grid.centre_lon_deg)
    return GridReach(max(0.0, to_centre_m - half_diagonal_m), speed_m_s * max(0.0, time_left_s))


MAX_FIX_GAP_WALL_S = 10.0
"""Positions late by this much wall time (a busy machine, a vehicle clock running fast) still
give every sample between them, unless the vehicle moved faster than it can."""


@dataclass(frozen=True)
class MissionStart:
    """Where a mission (re)starts, in mission seconds."""

    clock: MissionClock
    t_s: float
    next_metrics_s: float
    next_snapshot_s: float
    timer: SampleTimer
    """When and where the samples are taken from here on."""


async def wait_for_start(link: VehicleLink, start_posix_s: float,
                         finish_requested: Callable[[], bool]) -> bool:
    """Wait until the vehicle's clock reads ``start_posix_s``; False when finishing was asked
    first."""
    while link.position is None or link.position.time_s < start_posix_s:
        if finish_requested():
            return False
        await asyncio.sleep(0.02)
    return True


def mission_start(setup: MissionSetup, vsettings: VehicleSettings, state: ResumeState | None,
                  vehicle_now_s: float, speed_m_s: float, clock_rate: float = 1.0,
                  start_posix_s: float | None = None) -> MissionStart:
    """The mission clock and schedule of a mission beginning now (vehicle time
    ``vehicle_now_s``; its clock counts from ``start_posix_s``, default now), or resumed from
    ``state``: the next metrics and snapshot after the logged ones, the next sample after the
    last logged one. Samples are interpolated across a pause in the vehicle's positions of up
    to 30 s of its time or :data:`MAX_FIX_GAP_WALL_S` of wall time (``clock_rate``: vehicle
    seconds per wall second), whichever is longer."""
    next_metrics = next_snapshot = 0.0
    if state is None:
        clock = MissionClock(vehicle_now_s if start_posix_s is None
                             else min(start_posix_s, vehicle_now_s))
    else:
        clock = MissionClock(state.mission_start_posix_s, floor_s=state.last_time_s)
        out = setup.mission.output
        dt, st = out.metrics_interval_s, out.snapshot_interval_s
        last = state.next_metrics_s
        next_metrics = 0.0 if last is None else (math.floor(last / dt) + 1) * dt
        snaps = [r["time_s"] for r in state.metrics]
        next_snapshot = 0.0 if not snaps else (math.floor(max(snaps) / st) + 1) * st
    t = clock.mission_s(vehicle_now_s)
    interval = setup.mission.sensor.sample_interval_s
    next_sample = vsettings.start_time_s if vsettings.start_time_s > 0 else None
    if state is not None and state.samples:
        next_sample = float(state.samples[-1]["t"]) + interval
    timer = SampleTimer(interval, max_gap_s=max(30.0, clock_rate * MAX_FIX_GAP_WALL_S),
                        speed_m_s=speed_m_s, next_s=next_sample)
    return MissionStart(clock, t, next_metrics, next_snapshot, timer)
