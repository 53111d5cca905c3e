"""`auvsampler vehicle-sim`: run the built-in IMC vehicle (a stand-in for DUNE's LAUV simulator)."""

from __future__ import annotations

import argparse
import asyncio
import logging
from pathlib import Path

from auvsampler.commands._errors import RunError, UsageError
from auvsampler.commands._net_options import imc_address, loopback_host_port, port
from auvsampler.commands._paths import output_file
from auvsampler.commands._types import latitude_deg, longitude_deg, non_negative_float
from auvsampler.commands._types import positive_float as positive
from auvsampler.vehicle_sim import (
    DUNE_DEFAULT_POSITION_DEG,
    VehicleLimits,
    VehicleSim,
    VehicleSimConfig,
)

NAME = "vehicle-sim"
HELP = ("run a simulated IMC vehicle on loopback that behaves like DUNE's lauv-simulator-1 "
        "(announce, EstimatedState, PlanControl, FollowReference)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--name", default="lauv-simulator-1",
                        help="IMC system name (default: lauv-simulator-1)")
    parser.add_argument("--imc-id", type=imc_address, default=None,
                        help="IMC address, e.g. 0x00D1 (default: DUNE's id for "
                             "lauv-simulator-1, otherwise one derived from the name)")
    parser.add_argument("--lat", type=latitude_deg, default=None,
                        help="start latitude in degrees, with --lon (default: DUNE's 41.1850)")
    parser.add_argument("--lon", type=longitude_deg, default=None,
                        help="start longitude in degrees, with --lat (default: DUNE's -8.7062)")
    parser.add_argument("--speed-factor", type=positive, default=1.0, metavar="K",
                        help="run the simulated clock K times faster than real time: positions "
                             "advance K x, the FollowReference timeout counts simulated "
                             "seconds, messages carry simulated time (default 1)")
    parser.add_argument("--clock-anchor", type=non_negative_float, default=None, metavar="POSIX_S",
                        help="with --speed-factor: the simulated clock equals the wall clock at "
                             "this POSIX time and has run K times fast since, so vehicles "
                             "given the same anchor share one clock and a vehicle-sim started "
                             "again carries on its clock, as a rebooted vehicle does (default: "
                             "the clock starts at the wall time of the start)")
    parser.add_argument("--port", type=port, default=None,
                        help="IMC UDP port on 127.0.0.1 (default: first free from 6002, as DUNE)")
    parser.add_argument("--discovery-port", type=port, default=None,
                        help="UDP port for Announces (default: first free of 30100-30104)")
    parser.add_argument("--announce-to", type=loopback_host_port, action="append", default=[],
                        metavar="[HOST:]PORT",
                        help="also unicast the Announce here (repeatable; loopback only)")
    parser.add_argument("--max-speed", type=positive, default=VehicleLimits().max_speed_m_s,
                        help="speed limit in m/s (default 2.0)")
    parser.add_argument("--max-pitch", type=positive, default=VehicleLimits().max_pitch_deg,
                        metavar="DEG", help="pitch limit while changing depth: the vehicle "
                        "climbs or dives at most speed * sin(pitch) (default 15)")
    parser.add_argument("--accept-unannounced", action="store_true",
                        help="accept messages from systems that have not announced themselves "
                             "(DUNE drops them)")
    parser.add_argument("--lsf", default=None, metavar="FILE",
                        help="log all IMC traffic to this LSF file (.gz for gzip)")
    parser.add_argument("--duration", type=positive, default=None, metavar="SECONDS",
                        help="stop after this many wall-clock seconds (default: run until Ctrl-C)")
    parser.add_argument("--verbose", "-v", action="store_true", help="log every plan event")


def run(args: argparse.Namespace) -> int:
    if (args.lat is None) != (args.lon is None):
        given, missing = ("--lat", "--lon") if args.lon is None else ("--lon", "--lat")
        raise UsageError(f"{given} needs {missing} too: give the start position as both "
                         "--lat DEG and --lon DEG (or neither, for DUNE's default)")
    lat, lon = DUNE_DEFAULT_POSITION_DEG if args.lat is None else (args.lat, args.lon)
    if not args.name or any(c.isspace() for c in args.name):
        raise UsageError(f"--name must be an IMC system name without spaces, got {args.name!r}")
    if args.lsf is not None:
        output_file(args.lsf, "--lsf", f"{args.name}.lsf", suffixes=(".lsf", ".gz"))
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        config = VehicleSimConfig(
            name=args.name, imc_id=args.imc_id, lat_deg=lat, lon_deg=lon,
            speed_factor=args.speed_factor, clock_anchor_s=args.clock_anchor,
            imc_port=args.port,
            discovery_port=args.discovery_port, announce_to=tuple(args.announce_to),
            require_announce=not args.accept_unannounced, lsf_path=args.lsf,
            limits=VehicleLimits(max_speed_m_s=args.max_speed, max_pitch_deg=args.max_pitch),
        )
        sim = VehicleSim(config)
    except ValueError as exc:
        raise UsageError(str(exc)) from None

    fresh_lsf = args.lsf is not None and not Path(args.lsf).exists()
    started = False

    def ready() -> None:
        nonlocal started
        started = True
        print(f"vehicle-sim {config.name} (IMC 0x{sim.imc_id:04X}) on 127.0.0.1: "
              f"IMC port {sim.imc_port}, discovery port {sim.discovery_port}, "
              f"speed factor {config.speed_factor:g}", flush=True)
        if args.duration is not None:
            asyncio.get_running_loop().call_later(args.duration, sim.stop)

    try:
        asyncio.run(sim.serve_forever(ready))
    except RuntimeError as exc:
        if fresh_lsf and not started:  # nothing was logged: leave nothing behind
            Path(args.lsf).unlink(missing_ok=True)
        raise RunError(str(exc)) from None
    return 0
