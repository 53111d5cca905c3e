"""The soak's processes: one ocean server, two vehicles (vehicle-sims or DUNE simulators), two
actors, and the faults on them.

Every process writes its stdout and stderr to a file in the soak folder. Ports are fixed so a
restarted process comes back where its peers expect it (the soak runs in a private network
namespace, where they are free). DUNE takes the first free of the discovery ports 30100-30104,
so beside DUNE the actors hear on 30102 and 30103.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO

from auvsampler.imc.dune_config import find_etc_dir, write_dune_config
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
    """The soak's processes in ``out``: start, fault, restart, stop.

    ``dune`` (DUNE's executable) runs DUNE's lauv simulator for each vehicle, from a
    configuration written to ``out/dune-config`` (``dune_logging`` keeps DUNE's logger on),
    instead of `auvsampler vehicle-sim`.
    """

    def __init__(self, out: Path, config: str, speed_factor: float, hours: float,
                 dune: Path | None = None, dune_logging: bool = False) -> None:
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
        self.dune = dune
        self.dune_commands = self._dune_configs(dune, dune_logging) if dune else []
        self.actor_discovery_ports = VEHICLE_DISCOVERY_PORTS if dune else DISCOVERY_PORTS

    def _dune_configs(self, dune: Path, logging: bool) -> list[list[str]]:
        etc = find_etc_dir(dune)
        if etc is None:
            raise SystemExit(f"soak: cannot find DUNE's etc folder for {dune}")
        return [write_dune_config(etc, self.out / "dune-config", vehicle=name,
                                  udp_port=VEHICLE_IMC_PORTS[k], logging=logging).command(dune)
                for k, name in enumerate(self.names)]

    # -- paths ------------------------------------------------------------------------------
    def run_dir(self, k: int) -> Path:
        return self.out / f"run-{self.names[k]}"

    def log_of(self, k: int) -> Path:
        return self.run_dir(k) / f"agent-{self.names[k]}.log"

    def vehicle_output(self, k: int) -> Path:
        kind = "dune" if self.dune else "vehicle-sim"
        return self.out / f"{kind}-{self.names[k]}.txt"

    def dune_log_outputs(self, k: int, since_s: float) -> list[Path]:
        """The Output.txt of DUNE's own logs of vehicle ``k`` begun since POSIX ``since_s``
        (DUNE logs under its build folder's log/, an installed one under ../log)."""
        if self.dune is None:
            return []
        found = []
        for base in (self.dune.parent / "log", self.dune.parent.parent / "log"):
            found += [p for p in (base / self.names[k]).glob("*/*/Output.txt")
                      if p.stat().st_mtime >= since_s]
        return sorted(found)

    # -- processes --------------------------------------------------------------------------
    def _spawn(self, args: list[str], output: str) -> subprocess.Popen[bytes]:
        """Start `auvsampler ARGS`, or ARGS itself when it is an executable's path."""
        fh = open(self.out / output, "ab")  # noqa: SIM115 - closed in stop_all
        self._files.append(fh)
        if Path(args[0]).is_absolute():
            return subprocess.Popen(args, stdout=fh, stderr=subprocess.STDOUT, cwd=self.out)
        return subprocess.Popen([sys.executable, "-m", "auvsampler", *args], stdout=fh,
                                stderr=subprocess.STDOUT)

    def _start_ocean(self) -> None:
        self.starts["ocean"] += 1
        self.ocean = self._spawn(["oceanserver", "--port", str(OCEAN_PORT)], "oceanserver.txt")

    def _start_vehicle(self, k: int) -> None:
        self.starts["vehicle"][k] += 1
        if self.dune:
            self.vehicles[k] = self._spawn(self.dune_commands[k], self.vehicle_output(k).name)
            return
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
                "--discovery-port", str(self.actor_discovery_ports[k])]
        if resume:
            args.append("--resume")
        else:
            args += ["--config", self.config, "--hours", f"{self.hours:g}"]
        self.actors[k] = self._spawn(args, f"actor-{self.names[k]}.txt")

    def start(self) -> None:
        self._start_ocean()
        for k in (0, 1):
            self._start_vehicle(k)
        time.sleep(5.0 if self.dune else 2.0)  # the server and vehicles up before the actors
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
