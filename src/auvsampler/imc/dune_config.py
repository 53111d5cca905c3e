"""A DUNE configuration for running a DUNE simulator beside auvsampler on one machine.

`write_dune_config` writes a folder DUNE is started from (``dune -d FOLDER -c NAME -p
Simulation``): an ``.ini`` that ``[Require]``s a configuration of DUNE's own ``etc`` folder
(default ``lauv-simulator-1``) and turns off what does not belong on a shared machine (the
multicast and broadcast announces, the HTTP, FTP and TCP servers, the simulated acoustic modem,
the swarm formation and, unless asked, DUNE's logger), plus the symlinks the included files
resolve through. A vehicle name other than the base's gets an IMC address of its own, so two
simulators can run side by side.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from auvsampler.imc.messages import BROADCAST_ID, vehicle_imc_id

DEFAULT_BASE = "lauv-simulator-1"
ETC_LINK = "dune-etc"
"""The symlink to DUNE's etc folder that the generated ``.ini`` requires its base through."""
SIMULATION_LINK = "simulation"
"""DUNE's simulators read their data relative to the configuration folder."""
ADDRESSES_FILE = Path("common") / "imc-addresses.ini"
CONFIG_PREFIX = "auvsampler-"

OVERRIDES = """\
[Transports.Announce]
Enable Multicast = 0
Enable Broadcast = 0
Enable Loopback = 1

[Transports.HTTP]
Enabled = Never

[Transports.FTP]
Enabled = Never

[Transports.TCP.Server/BackSeat]
Enabled = Never

[Transports.TCP.Server/SlaveCPU]
Enabled = Never

[Simulators.AcousticModem]
Enabled = Never

[Maneuver.VehicleFormation.Swarm]
Enabled = Never
"""
LOGGING_OFF = "\n[Transports.Logging]\nEnabled = Never\n"

_SECTION = re.compile(r"^\s*\[([^\]]+)\]")
_KEY = re.compile(r"^\s*([^#=\s][^=]*?)\s*=\s*(\S+)")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class DuneConfigError(ValueError):
    """A DUNE folder, base configuration, vehicle name or address that cannot be used;
    ``what`` names the argument of `write_dune_config` (or "executable") it is about."""

    def __init__(self, what: str, message: str) -> None:
        super().__init__(message)
        self.what = what


@dataclass(frozen=True)
class DuneConfig:
    """A written configuration: where it is and what DUNE will be."""

    folder: Path
    name: str
    """The configuration name (``-c``): the ``.ini`` file's name without the suffix."""
    vehicle: str
    imc_id: int
    udp_port: int | None
    """The IMC UDP port set in the ``.ini`` (None: DUNE's 6002, or the next free of five)."""

    def command(self, executable: str | os.PathLike[str] = "dune") -> list[str]:
        """The command line that starts DUNE with this configuration."""
        return [str(executable), "-d", str(self.folder), "-c", self.name, "-p", "Simulation"]


def dune_executable(where: str | os.PathLike[str]) -> Path:
    """DUNE's executable from its build folder or the executable itself."""
    path = Path(where).expanduser()
    exe = path / "dune" if path.is_dir() else path
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        raise DuneConfigError("executable", f"{where}: no executable dune there (give DUNE's "
                              "build folder or its dune executable)")
    return exe


def find_etc_dir(executable: Path) -> Path | None:
    """DUNE's etc folder for a built executable: the source tree CMake recorded, else the
    folders beside the build (None when none is found)."""
    candidates = []
    cache = executable.parent / "CMakeCache.txt"
    if cache.is_file():
        m = re.search(r"^CMAKE_HOME_DIRECTORY:INTERNAL=(.+)$", cache.read_text(errors="replace"),
                      re.M)
        if m:
            candidates.append(Path(m.group(1).strip()) / "etc")
    candidates += [executable.parent.parent / "etc", executable.parent / "etc"]
    return next((c for c in candidates if is_etc_dir(c)), None)


def is_etc_dir(path: Path) -> bool:
    """True for a DUNE etc folder (its address table and the AUV configurations)."""
    return (path / ADDRESSES_FILE).is_file() and (path / "auv").is_dir()


def imc_addresses(etc_dir: Path) -> dict[str, int]:
    """DUNE's address table: system name -> IMC id."""
    table: dict[str, int] = {}
    section = None
    for line in (etc_dir / ADDRESSES_FILE).read_text(errors="replace").splitlines():
        if m := _SECTION.match(line):
            section = m.group(1).strip()
        elif section == "IMC Addresses" and (m := _KEY.match(line)):
            try:
                table[m.group(1)] = int(m.group(2), 0)
            except ValueError:
                continue
    return table


def base_vehicle(ini: Path) -> str:
    """The ``[General] Vehicle`` a DUNE configuration names (its file name if it names none)."""
    m = re.search(r"^\s*Vehicle\s*=\s*(\S+)", ini.read_text(errors="replace"), re.M)
    return m.group(1) if m else ini.stem


def _address(table: dict[str, int], vehicle: str, imc_id: int | None) -> int:
    if imc_id is None:
        imc_id = table.get(vehicle, vehicle_imc_id(vehicle))
    if not 0 < imc_id < BROADCAST_ID:
        raise DuneConfigError("imc_id", f"IMC id {imc_id:#06x} outside 0x0001..0xFFFE")
    owner = next((n for n, i in table.items() if i == imc_id and n != vehicle), None)
    if owner is not None:
        raise DuneConfigError("imc_id", f"IMC id 0x{imc_id:04X} belongs to {owner} in DUNE's "
                              f"{ADDRESSES_FILE}; choose another")
    return imc_id


def _link_is_there(folder: Path, name: str, target: Path) -> bool:
    """True when ``folder/name`` already links to ``target``; raises when something else is
    there."""
    link = folder / name
    if link.is_symlink():
        if link.resolve() == target.resolve():
            return True
        raise DuneConfigError("folder", f"{link} points at {os.readlink(link)}, not {target}; "
                              "give a folder of its own")
    if link.exists():
        raise DuneConfigError("folder", f"{link} exists and is not a symlink; give a folder of "
                              "its own")
    return False


def dune_ini_text(base: str, identity: tuple[str, int] | None = None,
                  udp_port: int | None = None, logging: bool = False) -> str:
    """The generated ``.ini``: the base, the overrides, then the vehicle's (name, IMC id) when
    it is not the base's own."""
    parts = [f"[Require {ETC_LINK}/{base}.ini]\n", "\n", OVERRIDES]
    if not logging:
        parts.append(LOGGING_OFF)
    if udp_port is not None:
        parts.append(f"\n[Transports.UDP]\nLocal Port = {udp_port}\n")
    if identity is not None:
        name, imc_id = identity
        parts.append(f"\n[General]\nVehicle = {name}\n\n[IMC Addresses]\n"
                     f"{name} = 0x{imc_id:04X}\n")
    return "".join(parts)


def write_dune_config(etc_dir: str | os.PathLike[str], folder: str | os.PathLike[str],
                      base: str = DEFAULT_BASE, vehicle: str | None = None,
                      imc_id: int | None = None, udp_port: int | None = None,
                      logging: bool = False) -> DuneConfig:
    """Write (or rewrite) ``folder`` with a configuration for ``vehicle`` built on ``base``.

    ``vehicle`` defaults to the base's; a vehicle of another name gets ``imc_id``, its id in
    DUNE's address table, or one derived from its name (as `auvsampler vehicle-sim` does),
    refused when another system of the table has it. Several vehicles may share a folder: each
    has its own ``auvsampler-VEHICLE.ini``.
    """
    etc = Path(etc_dir).expanduser().absolute()
    if not is_etc_dir(etc):
        raise DuneConfigError("etc_dir", f"{etc_dir} is not DUNE's etc folder (no "
                              f"{ADDRESSES_FILE} and auv/ in it)")
    ini = etc / f"{base}.ini"
    if not _NAME.match(base) or not ini.is_file():
        raise DuneConfigError("base", f"no configuration {base!r} in {etc_dir} (e.g. "
                              f"{DEFAULT_BASE})")
    own = base_vehicle(ini)
    name = own if vehicle is None else vehicle
    if not _NAME.match(name):
        raise DuneConfigError("vehicle", f"vehicle name {name!r}: use letters, digits, '.', '_' "
                              "and '-'")
    if udp_port is not None and not 0 < udp_port < 65536:
        raise DuneConfigError("udp_port", f"UDP port {udp_port} outside 1..65535")
    table = imc_addresses(etc)
    address = _address(table, name, imc_id)
    out = Path(folder).expanduser().absolute()
    if out.exists() and not out.is_dir():
        raise DuneConfigError("folder", f"{folder} is a file; give a folder (it is created if "
                              "missing)")
    links = {ETC_LINK: etc, SIMULATION_LINK: etc / "simulation"}
    missing = [n for n, target in links.items() if not _link_is_there(out, n, target)]
    out.mkdir(parents=True, exist_ok=True)
    for n in missing:
        (out / n).symlink_to(links[n])
    own_identity = name == own and table.get(name) == address
    text = dune_ini_text(base, None if own_identity else (name, address), udp_port, logging)
    config = f"{CONFIG_PREFIX}{name}"
    (out / f"{config}.ini").write_text(text)
    return DuneConfig(folder=out, name=config, vehicle=name, imc_id=address, udp_port=udp_port)
