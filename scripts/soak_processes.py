"""The soak's processes: one ocean server, two vehicle-sims, two actors, and the faults on them.

Every process writes its stdout and stderr to a file in the soak folder. Ports are fixed so a
restarted process comes back where its peers expect it (the soak runs in a private network
namespace, where they are free).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO

from auvsampler.mission.scenarios import load_scenario

OCEAN_PORT = 28813
ACTOR_IMC_PORTS = (6101, 6102)
VEHICLE_IMC_PORTS = (6002, 6003)
DISCOVERY_PORTS = (30100, 30101)
"""The actors'; the vehicles hear on 30102 and 30103 (announces go to all of 30100-30104)."""
VEHICLE_DISCOVERY_PORTS = (30102, 30103)
NFT_TABLE = "auvsampler_soak"


def mission_time_s(log: Path) -> float:
    """The latest mission time an actor's log has reached (0 before it has one)."""
    try:
        with open(log, "rb") as fh:
            fh.seek(0, 2)
            size = fh.tell()
            fh.seek(max(0, size - 16384))
            tail = fh.read().splitlines()
    except FileNotFoundError:
        return 0.0
    for line in reversed(tail):
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if isinstance(rec, dict) and isinstance(rec.get("t"), int | float):
            return float(rec["t"])
    return 0.0


class Fleet:
    """The soak's processes in ``out``: start, fault, restart, stop."""

    def __init__(self, out: Path, config: str, speed_factor: float, hours: float) -> None:
        mission = load_scenario(config)
        if len(mission.vehicles) != 2:
            raise SystemExit(f"soak: the mission {config!r} has {len(mission.vehicles)} "
                             "vehicles; it needs two")
        self.out = out
        self.config = config
        self.speed_factor = speed_factor
        self.hours = hours
        self.names = [v.name for v in mission.vehicles]
        self.clock_anchor_s = time.time()
        """The vehicles share one clock, which a rebooted vehicle carries on."""
        self.ocean: subprocess.Popen[bytes] | None = None
        self.vehicles: list[subprocess.Popen[bytes] | None] = [None, None]
        self.actors: list[subprocess.Popen[bytes] | None] = [None, None]
        self.actor_exits: list[list[int]] = [[], []]
        self.starts = {"ocean": 0, "vehicle": [0, 0], "actor": [0, 0]}
        self._files: list[IO[bytes]] = []

    # -- paths ------------------------------------------------------------------------------
    def run_dir(self, k: int) -> Path:
        return self.out / f"run-{self.names[k]}"

    def log_of(self, k: int) -> Path:
        return self.run_dir(k) / f"agent-{self.names[k]}.log"

    def vehicle_output(self, k: int) -> Path:
        return self.out / f"vehicle-sim-{self.names[k]}.txt"

    # -- processes --------------------------------------------------------------------------
    def _spawn(self, args: list[str], output: str) -> subprocess.Popen[bytes]:
        fh = open(self.out / output, "ab")  # noqa: SIM115 - closed in stop_all
        self._files.append(fh)
        return subprocess.Popen([sys.executable, "-m", "auvsampler", *args], stdout=fh,
                                stderr=subprocess.STDOUT)

    def _start_ocean(self) -> None:
        self.starts["ocean"] += 1
        self.ocean = self._spawn(["oceanserver", "--port", str(OCEAN_PORT)], "oceanserver.txt")

    def _start_vehicle(self, k: int) -> None:
        self.starts["vehicle"][k] += 1
        self.vehicles[k] = self._spawn(
            ["vehicle-sim", "-v", "--name", self.names[k], "--speed-factor",
             str(self.speed_factor), "--clock-anchor", f"{self.clock_anchor_s:.3f}",
             "--port", str(VEHICLE_IMC_PORTS[k]),
             "--discovery-port", str(VEHICLE_DISCOVERY_PORTS[k])],
            self.vehicle_output(k).name)

    def _start_actor(self, k: int, resume: bool) -> None:
        self.starts["actor"][k] += 1
        args = ["run", "--vehicle", self.names[k], "--place", "--out", str(self.run_dir(k)),
                "--ocean", f"127.0.0.1:{OCEAN_PORT}", "--imc-port", str(ACTOR_IMC_PORTS[k]),
                "--discovery-port", str(DISCOVERY_PORTS[k])]
        if resume:
            args.append("--resume")
        else:
            args += ["--config", self.config, "--hours", f"{self.hours:g}"]
        self.actors[k] = self._spawn(args, f"actor-{self.names[k]}.txt")

    def start(self) -> None:
        self._start_ocean()
        for k in (0, 1):
            self._start_vehicle(k)
        time.sleep(2.0)  # the server and the vehicles up before the actors look for them
        for k in (0, 1):
            self._start_actor(k, resume=False)

    def finished(self) -> bool:
        """Both actors ended by themselves (a killed one is restarted by inject)."""
        return all(a is not None and a.poll() is not None for a in self.actors)

    def keep_alive(self) -> None:
        """Record actors that ended on their own (their exit code)."""
        for k, a in enumerate(self.actors):
            if a is not None and a.poll() is not None and len(self.actor_exits[k]) < \
                    self.starts["actor"][k]:
                self.actor_exits[k].append(a.returncode)

    def wait_actors(self, timeout_s: float) -> None:
        for a in self.actors:
            if a is not None:
                a.wait(timeout_s)
        self.keep_alive()

    # -- faults -----------------------------------------------------------------------------
    def inject(self, what: str, k: int) -> None:
        if what == "ocean_down" and self.ocean is not None:
            self.ocean.kill()
            self.ocean.wait()
        elif what == "ocean_up":
            self._start_ocean()
        elif what == "vehicle_down" and self.vehicles[k] is not None:
            self.vehicles[k].kill()  # type: ignore[union-attr]
            self.vehicles[k].wait()  # type: ignore[union-attr]
        elif what == "vehicle_up":
            self._start_vehicle(k)
        elif what == "actor_kill" and self.actors[k] is not None:
            actor = self.actors[k]
            assert actor is not None
            actor.kill()
            actor.wait()
            self.actor_exits[k].append(actor.returncode)
            self._start_actor(k, resume=True)
        elif what == "silence_on":
            self._nft(True)
        elif what == "silence_off":
            self._nft(False)

    def _nft(self, on: bool) -> None:
        """Drop (or again pass) the UDP between the two actors' IMC ports."""
        if not on:
            subprocess.run(["nft", "delete", "table", "inet", NFT_TABLE], check=True)
            return
        a, b = ACTOR_IMC_PORTS
        rules = (f"table inet {NFT_TABLE} {{\n chain input {{\n"
                 "  type filter hook input priority 0; policy accept;\n"
                 f"  udp sport {a} udp dport {b} drop\n  udp sport {b} udp dport {a} drop\n"
                 " }\n}\n")
        subprocess.run(["nft", "-f", "-"], input=rules.encode(), check=True)

    def stop_all(self) -> None:
        procs = [p for p in [*self.actors, *self.vehicles, self.ocean] if p is not None]
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
        subprocess.run(["nft", "delete", "table", "inet", NFT_TABLE], check=False,
                       stderr=subprocess.DEVNULL)
        for fh in self._files:
            fh.close()
