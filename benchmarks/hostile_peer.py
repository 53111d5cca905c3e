"""The issue's poisoning of an actor, with and without the checks on what peers send.

    python benchmarks/hostile_peer.py [--hours 1.0] [--speed 50] [--cells 600]

One actor of the default mission (lauv-simulator-1, its peer lauv-simulator-2) drives a
vehicle-sim at ``--speed`` times real time on loopback; a UDP socket announces itself as
lauv-simulator-2's actor (auvsampler-lauv-simulator-2) and sends ``--cells`` cells of that
peer inside the grid with temperatures 1e6, -1e6 and NaN C (60 a message) once the mission
runs. Prints the actor's final map MAE with the checks (as shipped) and without them (the
sharing policy built with ``checks=None``, as before), and what was refused. Run it inside a
private network namespace: ``unshare -n sh -c 'ip link set lo up; python ...'``.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from hostile_support import SPOOF_IMC_ID, Spoofer, poison  # noqa: E402
from test_actor_e2e import ActorThread, Sims  # noqa: E402

import auvsampler.mission.runner as runner_module  # noqa: E402
from auvsampler.actor.settings import ActorSettings  # noqa: E402
from auvsampler.mission.scenarios import load_scenario  # noqa: E402
from oceanserver.server import ServerThread  # noqa: E402
from oceanserver.sinmod import SinmodField  # noqa: E402

NAME, PEER = "lauv-simulator-1", "lauv-simulator-2"


def run(checks: bool, hours: float, speed: float, cells: int) -> dict[str, Any]:
    mission = load_scenario("default")
    mission = dataclasses.replace(mission, duration_h=hours)
    original = runner_module.PeerChecks
    if not checks:
        runner_module.PeerChecks = lambda *a, **k: None  # type: ignore[assignment]
    from auvsampler import default_data_file

    srv = ServerThread(SinmodField.open(default_data_file()), port=0)
    srv.start()
    fleet = Sims([NAME], speed_factor=speed)
    spoofer = Spoofer(PEER)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            settings = ActorSettings(mission=mission, vehicle=NAME, out_dir=Path(tmp) / NAME,
                                     ocean_port=srv.address[1], place=True, peers=(PEER,))
            at = ActorThread(settings, fleet.sims[NAME])
            ports = [at.actor.discovery_port, at.actor.link.imc_port]
            while not (at.actor.mission_time_s > 60
                       and at.actor.carrier.peer_of(SPOOF_IMC_ID) == PEER):
                spoofer.announce(ports)
                time.sleep(0.1)
            now = at.actor.mission_clock.start_posix_s + at.actor.mission_time_s - 5.0
            for msg in poison(at.actor.setup.grid, PEER, cells, now):
                spoofer.send(msg, ports[1])
            summary = at.join(3600.0 * hours / speed * 3 + 120)
            if at.error is not None:
                raise at.error
            return summary or {}
    finally:
        spoofer.close()
        fleet.close()
        srv.stop()
        runner_module.PeerChecks = original


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--speed", type=float, default=50.0)
    parser.add_argument("--cells", type=int, default=600)
    args = parser.parse_args()
    print(f"default mission, {NAME} alone, {args.hours:g} h at {args.speed:g}x; "
          f"{args.cells} spoofed cells of {PEER}")
    print(f"{'checks':<8} {'prior MAE C':>12} {'final MAE C':>14} {'peer cells':>11}  rejects")
    for checks in (False, True):
        s = run(checks, args.hours, args.speed, args.cells)
        pv = s["per_vehicle"][NAME]
        print(f"{'on' if checks else 'off':<8} {s['mae_prior']:>12.5f} {s['mae_final']:>14.6g} "
              f"{pv['peer_cells_received']:>11}  {pv.get('peer_rejects', {})}")


if __name__ == "__main__":
    asyncio.set_event_loop_policy(asyncio.DefaultEventLoopPolicy())
    main()
