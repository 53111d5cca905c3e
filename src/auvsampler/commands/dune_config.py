"""`auvsampler dune-config`: write a DUNE configuration for a simulator beside auvsampler."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from auvsampler.commands._errors import UsageError
from auvsampler.commands._net_options import imc_address, port
from auvsampler.commands._paths import input_dir, output_dir
from auvsampler.imc import (
    DEFAULT_BASE,
    DuneConfigError,
    dune_executable,
    find_etc_dir,
    write_dune_config,
)

NAME = "dune-config"
HELP = ("write a DUNE configuration folder for a lauv simulator beside auvsampler (loopback "
        "announces, no servers; another vehicle name and IMC id for a second simulator) and "
        "print the command that starts DUNE")
OPTIONS = {"executable": "--dune", "etc_dir": "--etc", "folder": "--out", "base": "--base",
           "vehicle": "--vehicle", "imc_id": "--imc-id", "udp_port": "--udp-port"}
"""The option each argument of `write_dune_config` comes from."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dune", default=None, metavar="PATH",
                        help="DUNE's build folder or its dune executable: the printed command "
                             "starts it, and its etc folder is found from it")
    parser.add_argument("--etc", default=None, metavar="DIR",
                        help="DUNE's etc folder (default: the one of --dune's source tree)")
    parser.add_argument("--out", default="dune-config", metavar="DIR",
                        help="folder to write (default: dune-config); vehicles may share one")
    parser.add_argument("--base", default=DEFAULT_BASE,
                        help=f"DUNE configuration to build on (default: {DEFAULT_BASE})")
    parser.add_argument("--vehicle", default=None,
                        help="vehicle (IMC system) name (default: the base's, e.g. "
                             "lauv-simulator-1); e.g. lauv-simulator-2 for a second simulator")
    parser.add_argument("--imc-id", type=imc_address, default=None,
                        help="IMC address of the vehicle, e.g. 0x00D3 (default: DUNE's for a "
                             "name in its address table, otherwise the one `auvsampler "
                             "vehicle-sim` derives from the name)")
    parser.add_argument("--udp-port", type=port, default=None,
                        help="DUNE's IMC UDP port (default: DUNE's 6002, or the next free one)")
    parser.add_argument("--logging", action="store_true",
                        help="keep DUNE's logger on (it writes under the build folder's log/)")


def run(args: argparse.Namespace) -> int:
    out = output_dir(args.out, "--out")
    if args.udp_port == 0:
        raise UsageError("--udp-port 0: DUNE needs a fixed port (leave it out for DUNE's own)")
    try:
        exe = dune_executable(args.dune) if args.dune is not None else None
    except DuneConfigError as exc:
        raise UsageError(f"--dune {exc}") from None
    if args.etc is not None:
        etc = input_dir(args.etc, "--etc", "DUNE's etc folder")
    elif exe is not None:
        found = find_etc_dir(exe)
        if found is None:
            raise UsageError(f"--dune {args.dune}: cannot find DUNE's etc folder beside it; "
                             "give --etc DIR")
        etc = found
    else:
        raise UsageError("give --dune PATH (DUNE's build folder) or --etc DIR (DUNE's etc "
                         "folder)")
    try:
        config = write_dune_config(etc, out, base=args.base, vehicle=args.vehicle,
                                   imc_id=args.imc_id, udp_port=args.udp_port,
                                   logging=args.logging)
    except DuneConfigError as exc:
        raise UsageError(f"{OPTIONS[exc.what]}: {exc}") from None
    ini = Path(config.folder) / f"{config.name}.ini"
    print(f"wrote {ini} for {config.vehicle} (IMC 0x{config.imc_id:04X}); DUNE multicasts on "
          "every interface, so start it in a loopback-only network namespace with the actors, "
          "e.g. unshare -n sh -c 'ip link set lo up; ...'", file=sys.stderr)
    print(shlex.join(config.command(exe if exe is not None else "dune")))
    return 0
