"""A long soak of two IMC actors against two vehicles, with faults on a schedule.

Starts an ocean server, two `auvsampler vehicle-sim`s (``--speed-factor``, default 50) and two
`auvsampler run --place` actors of a two-vehicle mission (default: the default scenario, 13 h),
each as its own process, and injects, at mission times read from the actors' logs:

- the ocean server killed (SIGKILL) every hour and restarted ``--ocean-down-s`` later;
- a peer silent for ``--silence-min`` minutes (the UDP between the two actors dropped by an
  nftables rule; needs root, so the script runs itself in a private network namespace);
- a vehicle rebooted (its vehicle-sim killed and started again where DUNE starts);
- each actor killed with SIGKILL once and resumed (`auvsampler run --resume`).

At the end it reads both run folders and logs and prints the checks: no sample lost or
assimilated twice (samples, own and peers' cells unique by time and id, every cell of each
vehicle held by the other, no ocean sample missing), no FollowReference timeout or path-control
error on either vehicle, a complete run folder for each, plus the figures (wall time, messages,
bytes, plan restarts, final MAE). It exits 1 when a check fails. All processes' output is kept in
``--out``. Linux only; not a test (it runs for about 16 minutes at the default speed).

``--dune BUILD`` drives two real DUNE lauv simulators instead (configurations written by
`auvsampler.imc.dune_config`, output in ``dune-VEHICLE.txt``), in real time and without faults
unless they are asked for; it always runs in a private network namespace, as DUNE multicasts
on every interface.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from soak_checks import Fault, check_run, print_report  # noqa: E402
from soak_processes import Fleet, mission_time_s  # noqa: E402

from auvsampler.imc.dune_config import DuneConfigError, dune_executable  # noqa: E402

NETNS_FLAG = "--in-netns"
FAULT_DEFAULTS = {"ocean_down_s": 300.0, "silence_min": 30.0, "reboot_at_h": 5.0,
                  "kill_at_h": [7.0, 9.5], "speed_factor": 50.0}
"""The defaults of the options left out, beside the built-in vehicles."""
DUNE_DEFAULTS = {"ocean_down_s": 0.0, "silence_min": 0.0, "reboot_at_h": None,
                 "kill_at_h": [], "speed_factor": 1.0}
"""Beside DUNE: every fault off, real time."""


def _schedule(args: argparse.Namespace, hours: float) -> list[tuple[float, str, int]]:
    """(mission s, fault, vehicle index) in time order."""
    events: list[tuple[float, str, int]] = []
    h = 0.25
    while args.ocean_down_s > 0 and h < hours - 0.25:
        events.append((h * 3600.0, "ocean_down", 0))
        events.append((h * 3600.0 + args.ocean_down_s, "ocean_up", 0))
        h += 1.0
    if args.silence_min > 0:
        events.append((args.silence_at_h * 3600.0, "silence_on", 0))
        events.append((args.silence_at_h * 3600.0 + args.silence_min * 60.0, "silence_off", 0))
    if args.reboot_at_h is not None:
        events.append((args.reboot_at_h * 3600.0, "vehicle_down", 1))
        events.append((args.reboot_at_h * 3600.0 + args.reboot_s, "vehicle_up", 1))
    for k, at_h in enumerate(args.kill_at_h):
        events.append((at_h * 3600.0, "actor_kill", k % 2))
    return sorted(events)


def _run(args: argparse.Namespace) -> int:
    out = Path(args.out).resolve()
    if out.exists():
        if not args.force:
            print(f"soak: {out} exists; choose another --out or pass --force", file=sys.stderr)
            return 2
        shutil.rmtree(out)
    out.mkdir(parents=True)
    subprocess.run(["ip", "link", "set", "lo", "up"], check=False)
    fleet = Fleet(out, args.config, args.speed_factor, args.hours, dune=args.dune,
                  dune_logging=args.dune_logging)
    events = _schedule(args, args.hours)
    done: list[Fault] = []
    t_wall0, t_posix0 = time.monotonic(), time.time()
    overdue = False
    try:
        fleet.start()
        deadline = time.monotonic() + args.hours * 3600.0 / args.speed_factor * 1.5 + 900.0
        while not fleet.finished():
            if time.monotonic() > deadline:
                print("soak: the actors have not ended in 1.5 times the mission's wall time; "
                      "stopping them", file=sys.stderr)
                overdue = True
                break
            times = tuple(mission_time_s(fleet.log_of(k)) for k in (0, 1))
            now = max(times)
            while events and events[0][0] <= now:
                _at, what, k = events.pop(0)
                fleet.inject(what, k)
                done.append(Fault(what, k, times, time.time()))
                print(f"  t = {now / 3600.0:6.3f} h  {what} {fleet.names[k]}", flush=True)
            fleet.keep_alive()
            time.sleep(0.2)
        if not overdue:
            fleet.wait_actors(timeout_s=120.0)
    except KeyboardInterrupt:
        print("soak: interrupted; processes stopped, output kept in", out, file=sys.stderr)
        return 130
    finally:
        fleet.stop_all()
    wall_s = time.monotonic() - t_wall0
    results = [check_run(fleet, k, done, since_s=t_posix0) for k in (0, 1)]
    return print_report(results, done, wall_s, args.speed_factor, out)


def _fetch_imc_xml() -> None:
    """Have the IMC.xml for the actors' log folders in the cache before the network goes."""
    from auvsampler.actor.settings import LSF_MESSAGES
    from auvsampler.imc.imc_spec import ImcSpecError, installed_imc_xml

    try:
        installed_imc_xml(LSF_MESSAGES)
    except ImcSpecError as exc:
        print(f"soak: warning: the log folders will lack IMC.xml.gz: {exc}", file=sys.stderr)


def _in_private_netns(argv: list[str], nft: bool) -> None:
    """Run this script again inside a new network namespace (root only)."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        sys.exit("soak: DUNE and the peer silence need root and unshare(1) to run in a private "
                 "network namespace; run as root (or pass --silence-min 0 without --dune)")
    if nft and shutil.which("nft") is None:
        sys.exit("soak: the peer silence needs nftables' nft (Debian package nftables); "
                 "install it or pass --silence-min 0")
    _fetch_imc_xml()
    os.execvp("unshare", ["unshare", "-n", "--", sys.executable, os.path.abspath(__file__),
                          NETNS_FLAG, *argv])


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="default",
                    help="two-vehicle scenario or mission TOML (default: default)")
    ap.add_argument("--hours", type=float, default=13.0, help="mission hours (default 13)")
    ap.add_argument("--speed-factor", type=float, default=None,
                    help="vehicle-sim speed factor (default 50; DUNE runs in real time: 1)")
    ap.add_argument("--dune", type=Path, default=None, metavar="BUILD",
                    help="drive two DUNE lauv simulators (DUNE's build folder or executable) "
                         "instead of vehicle-sims; no faults unless asked")
    ap.add_argument("--dune-logging", action="store_true",
                    help="with --dune: keep DUNE's logger on and check its Output.txt as well")
    ap.add_argument("--ocean-down-s", type=float, default=None,
                    help="mission seconds the ocean server stays down each hour (default 300; "
                         "0: never; beside DUNE 0)")
    ap.add_argument("--silence-at-h", type=float, default=3.0)
    ap.add_argument("--silence-min", type=float, default=None,
                    help="minutes of peer silence (default 30, beside DUNE 0: none; otherwise "
                         "root is needed)")
    ap.add_argument("--reboot-at-h", type=float, default=None,
                    help="mission hour the second vehicle reboots (default 5; none beside DUNE)")
    ap.add_argument("--reboot-s", type=float, default=120.0,
                    help="mission seconds the rebooted vehicle is away (default 120)")
    ap.add_argument("--kill-at-h", type=float, nargs="*", default=None,
                    help="mission hours an actor is killed, alternating vehicles (default 7 "
                         "9.5; none beside DUNE)")
    ap.add_argument("--out", default="soak-out", help="output folder (default soak-out)")
    ap.add_argument("--force", action="store_true", help="replace --out if it exists")
    in_netns = NETNS_FLAG in argv
    args = ap.parse_args([a for a in argv if a != NETNS_FLAG])
    for key, value in (DUNE_DEFAULTS if args.dune else FAULT_DEFAULTS).items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    if args.dune is not None:
        try:
            args.dune = dune_executable(args.dune).resolve()
        except DuneConfigError as exc:
            ap.error(f"--dune {exc}")
        if args.speed_factor != 1.0:
            ap.error("--speed-factor: DUNE runs in real time only (1)")
    if args.speed_factor <= 0 or args.hours <= 0:
        ap.error("--speed-factor and --hours must be positive")
    if (args.silence_min > 0 or args.dune is not None) and not in_netns:
        _in_private_netns(argv, nft=args.silence_min > 0)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    return _run(args)


if __name__ == "__main__":
    sys.exit(main())
