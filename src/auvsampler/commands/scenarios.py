"""`auvsampler scenarios`: list the built-in scenarios."""

from __future__ import annotations

import argparse

NAME = "scenarios"
HELP = "list the built-in scenarios (usable by name wherever a mission file is taken)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--paths", action="store_true", help="also print each scenario's file")


def run(args: argparse.Namespace) -> int:
    from auvsampler.mission import load_scenario, scenario_names, scenario_path

    names = scenario_names()
    width = max(len(n) for n in names)
    for name in names:
        mission = load_scenario(name)
        vehicles = len(mission.vehicles)
        line = (f"{name:<{width}}  {vehicles} vehicle{'s' if vehicles > 1 else ' '}  "
                f"{mission.duration_h:>4g} h  comms={mission.communication.mode:<7}  "
                f"{mission.description}")
        print(line)
        if args.paths:
            print(f"{'':<{width}}  {scenario_path(name)}")
    return 0
