"""`auvsampler run`: the IMC actor of one vehicle, beside DUNE or `auvsampler vehicle-sim`."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from auvsampler.commands._errors import Interrupted, RunError, UsageError
from auvsampler.commands._net_options import host_port, loopback_host_port, port
from auvsampler.commands._paths import data_file, output_dir
from auvsampler.commands._types import non_negative_float, positive_float

if TYPE_CHECKING:
    from auvsampler.mission import MissionConfig

NAME = "run"
HELP = ("drive one vehicle (DUNE or vehicle-sim) over IMC: sample the ocean server, plan, share "
        "with peers, log everything; writes a run folder like `sim`")


def _peers(text: str) -> tuple[str, ...]:
    if text.strip().lower() in ("", "none"):
        return ()
    names = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [n for n in names if any(c.isspace() for c in n)]
    if bad:
        raise argparse.ArgumentTypeError(f"peer names may not contain spaces: {bad}")
    return names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle", required=True, metavar="NAME",
                        help="the vehicle to drive: its IMC system name, which is also its name "
                             "in the mission (default mission: lauv-simulator-1, "
                             "lauv-simulator-2)")
    parser.add_argument("--config", default="default", metavar="MISSION.toml|SCENARIO",
                        help="mission file or built-in scenario (default: default); with "
                             "--resume the run folder's config.toml is used")
    parser.add_argument("--ocean", type=host_port, default=("127.0.0.1", 28813),
                        metavar="HOST:PORT", help="ocean server (default 127.0.0.1:28813)")
    parser.add_argument("--peers", type=_peers, default=None, metavar="NAME,...",
                        help="peer vehicles to share with (default: the mission's other "
                             "vehicles; 'none' for none)")
    parser.add_argument("--place", action="store_true",
                        help="place a simulated vehicle at its start cell first (GpsFix "
                             "MANUAL_INPUT)")
    parser.add_argument("--hours", type=positive_float, default=None, metavar="H",
                        help="mission duration in hours of vehicle time (default: the "
                             "mission's)")
    parser.add_argument("--start-at", type=non_negative_float, default=None, metavar="POSIX_S",
                        help="begin the mission when the vehicle's clock reads this POSIX time "
                             "(actors given the same time begin together; one ready later "
                             "joins at the mission time it is then; default: when the vehicle "
                             "is ready)")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="run folder (default runs/VEHICLE-YYYYmmdd-HHMMSS; with --resume "
                             "the newest runs/VEHICLE-* holding a log)")
    parser.add_argument("--resume", action="store_true",
                        help="carry on the mission logged in the run folder")
    parser.add_argument("--data", metavar="FILE", default=None,
                        help="SINMOD or CF z-level netCDF file for the grid, prior and truth "
                             "(default: the mission's)")
    parser.add_argument("--imc-port", type=port, default=None,
                        help="IMC UDP port on 127.0.0.1 (default: first free of 6001-6030)")
    parser.add_argument("--discovery-port", type=port, default=None,
                        help="UDP port to hear Announces on (default: first free of "
                             "30100-30104)")
    parser.add_argument("--announce-to", type=loopback_host_port, action="append", default=[],
                        metavar="[HOST:]PORT",
                        help="also unicast the Announce here (repeatable; loopback only)")
    parser.add_argument("--no-lsf", action="store_true", help="do not log IMC traffic as LSF")
    parser.add_argument("-v", "--verbose", action="store_true", help="log plan events")


def _newest_run(vehicle: str) -> Path | None:
    from auvsampler.actor import log_file

    runs = [p for p in Path("runs").glob(f"{vehicle}-*") if log_file(p, vehicle).exists()]
    return max(runs, key=lambda p: log_file(p, vehicle).stat().st_mtime) if runs else None


def _mission_and_out(args: argparse.Namespace) -> tuple[MissionConfig, Path]:
    """The mission to run and its run folder, checked before anything is created."""
    from auvsampler.actor import log_file
    from auvsampler.mission import load_mission, load_scenario

    if args.data is not None:
        data_file(args.data, "--data", apart=True)
    if args.resume:
        out = Path(args.out) if args.out else _newest_run(args.vehicle)
        if out is None:
            raise UsageError(f"--resume: nothing to resume, no runs/{args.vehicle}-* folder "
                             "holds a log; give --out DIR")
        if not log_file(out, args.vehicle).exists():
            raise UsageError(f"--resume: nothing to resume, {log_file(out, args.vehicle)} does "
                             "not exist; give the --out folder of an earlier run of this vehicle")
        mission = load_mission(out / "config.toml")
    else:
        out = Path(args.out) if args.out else Path("runs") / (
            f"{args.vehicle}-{time.strftime('%Y%m%d-%H%M%S')}")
        output_dir(out, "--out")
        if out.is_dir() and any(out.iterdir()):
            raise UsageError(f"--out {out} is not empty; choose another --out, or add --resume "
                             "to carry on the mission logged there")
        mission = load_scenario(args.config)
    mission = mission.with_overrides(data_file=args.data)
    if args.data is None:
        data_file(mission.data_path(), f"{mission.source or mission.name}: data.file",
                  apart=True)
    mission.vehicle(args.vehicle)  # names the mission's vehicles when it is not one of them
    return mission, out


def run(args: argparse.Namespace) -> int:
    from auvsampler.actor import ActorSettings, MissionActor, actor_system_name, fix_mmap_threshold
    from auvsampler.imc import LinkConfig
    from auvsampler.mission import ConfigError, format_summary

    mission, out = _mission_and_out(args)
    fix_mmap_threshold()  # a long mission's freed arrays leave the resident set
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        settings = ActorSettings(
            mission=mission, vehicle=args.vehicle, out_dir=out, ocean_host=args.ocean[0],
            ocean_port=args.ocean[1], peers=args.peers, place=args.place,
            duration_s=None if args.hours is None else args.hours * 3600.0,
            start_posix_s=args.start_at,
            resume=args.resume, lsf=not args.no_lsf)
        link = LinkConfig(actor_system_name(args.vehicle), imc_port=args.imc_port,
                          discovery_port=args.discovery_port,
                          announce_to=tuple(args.announce_to))
        actor = MissionActor(settings, link)
    except ValueError as exc:  # ConfigError included
        raise UsageError(str(exc)) from None
    print(f"auvsampler run: {actor.system_name} (IMC 0x{actor.imc_id:04X}) drives "
          f"{args.vehicle}; run folder {out}", file=sys.stderr, flush=True)
    try:
        summary = asyncio.run(actor.run_mission())
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    except asyncio.CancelledError:
        raise Interrupted(f"aborted; resume with --resume --out {out}") from None
    except (RuntimeError, OSError, ValueError) as exc:
        raise RunError(str(exc)) from None
    if summary is None and actor.refusal is not None:
        raise RunError(f"the mission was not begun: {actor.refusal}")
    if summary is None:
        again = f"to try again, add --resume --out {out}"
        if (actor.stop_reason or "").startswith("interrupted"):
            raise Interrupted(f"stopped before the mission began; {again}")
        raise RunError(f"the mission never began (the vehicle never answered); start DUNE's "
                       f"{args.vehicle} or `auvsampler vehicle-sim --name {args.vehicle}`, then "
                       f"{again}")
    print(format_summary(summary))
    pv = summary["per_vehicle"][args.vehicle]
    print(f"waypoints reached {pv['waypoints_reached']}, peer cells received "
          f"{pv['peer_cells_received']}, plan restarts {pv['plan_restarts']}")
    missed = summary.get("ocean_samples_missing", 0)
    if missed:
        print(f"ocean samples missed {missed:,} (the ocean server at {args.ocean[0]}:"
              f"{args.ocean[1]} did not answer for them)")
    print(f"run folder: {out}")
    if pv["samples"] == 0:
        raise RunError(f"no sample was taken: {actor.no_samples_reason()}")
    return 0
