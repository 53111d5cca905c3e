"""Actors' IMC log folders read back by readers that are not ours: DUNE's `filter_log` (when
AUVSAMPLER_DUNE names a DUNE build that has it; skipped otherwise), imcpy's `LSFReader`, and
a generic XML parser for the folder's IMC.xml.gz.

Two actors share cells, so the logs hold HistoricData as well as the vehicle traffic. Everything
binds 127.0.0.1 on ephemeral ports and announces nowhere else.
"""

from __future__ import annotations

import asyncio
import gzip
import os
import struct
import subprocess
import sys
import threading
import time
import types
import xml.dom.minidom
from collections import Counter
from pathlib import Path

import imcpy
import pytest

from auvsampler import default_data_file
from auvsampler.actor.mission_actor import MissionActor
from auvsampler.actor.settings import ActorSettings, actor_system_name
from auvsampler.imc.link_config import LinkConfig
from auvsampler.imc.lsf import read_lsf
from auvsampler.mission.config_parse import load_mission
from auvsampler.vehicle_sim.vehicle import VehicleSim, VehicleSimConfig
from oceanserver.server import ServerThread
from oceanserver.sinmod import SinmodField

NAMES = ("lauv-simulator-1", "lauv-simulator-2")
MISSION = """
name = "readers"
duration_h = 0.1
[grid]
nx = 16
ny = 16
cell_size_m = 100.0
[output]
metrics_interval_s = 60.0
[[vehicles]]
name = "lauv-simulator-1"
start_cell = [0, 0]
[[vehicles]]
name = "lauv-simulator-2"
start_cell = [0, 15]
"""
_HEADER = struct.Struct("<HHHdHBHB")


def _run_actors(tmp: Path) -> dict[str, Path]:
    """A short two-vehicle mission (vehicle-sims 50x); returns each vehicle's log folder."""
    (tmp / "mission.toml").write_text(MISSION)
    mission = load_mission(tmp / "mission.toml")
    ocean = ServerThread(SinmodField.open(default_data_file()), port=0)
    ocean.start()
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    sims = {n: VehicleSim(VehicleSimConfig(name=n, imc_port=0, discovery_port=0,
                                           announce_ports=(), speed_factor=50.0)) for n in NAMES}
    for sim in sims.values():
        asyncio.run_coroutine_threadsafe(sim.start(), loop).result(10)
    actors = {}
    for n in NAMES:
        settings = ActorSettings(mission=mission, vehicle=n, out_dir=tmp / n,
                                 ocean_port=ocean.address[1], place=True,
                                 peers=tuple(p for p in NAMES if p != n))
        link = LinkConfig(actor_system_name(n), imc_port=0, discovery_port=0, announce_ports=(),
                          announce_to=(("127.0.0.1", sims[n].discovery_port),),
                          announce_period_s=0.5)
        actors[n] = MissionActor(settings, link)
    errors: list[BaseException] = []

    def run(actor: MissionActor) -> None:
        try:
            asyncio.run(actor.run_mission())
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(a,), daemon=True) for a in actors.values()]
    try:
        for t in threads:
            t.start()
        deadline = time.monotonic() + 30
        while any(a.discovery_port is None for a in actors.values()):
            assert all(t.is_alive() for t in threads) and time.monotonic() < deadline, errors
            time.sleep(0.01)
        for n, a in actors.items():  # tell each actor where its peer listens
            a.config.announce_to += tuple(("127.0.0.1", actors[p].discovery_port)
                                          for p in NAMES if p != n)
        for t in threads:
            t.join(120)
        assert not errors and not any(t.is_alive() for t in threads), errors
    finally:
        for sim in sims.values():
            asyncio.run_coroutine_threadsafe(sim.close(), loop).result(10)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(10)
        loop.close()
        ocean.stop()
    return {n: tmp / n / f"imc-{n}" for n in NAMES}


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    return _run_actors(tmp_path_factory.mktemp("readers"))


def _packets(data: bytes) -> list[bytes]:
    out, offset = [], 0
    while offset < len(data):
        size = _HEADER.unpack_from(data, offset)[2]
        end = offset + _HEADER.size + size + 2
        out.append(data[offset:end])
        offset = end
    return out


def _filter_log() -> Path:
    where = os.environ.get("AUVSAMPLER_DUNE")
    if not where:
        pytest.skip("AUVSAMPLER_DUNE is not set (DUNE build directory)")
    build = Path(where) if Path(where).is_dir() else Path(where).parent
    exe = build / "filter_log"
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        pytest.skip(f"no filter_log in {build} (make filter_log there)")
    return exe


def test_the_folders_are_dunes_layout_with_historic_data(folders) -> None:
    for folder in folders.values():
        assert sorted(p.name for p in folder.iterdir()) == ["Data.lsf.gz", "IMC.xml.gz"]
        kinds = Counter(type(m).__name__ for m in read_lsf(folder))
        assert kinds["HistoricData"] > 0 and kinds["EstimatedState"] > 0
        assert kinds["FollowReference"] == 0  # it travels inside PlanControl
        assert kinds["PlanControl"] > 0 and kinds["LoggingControl"] == 2


def test_dunes_filter_log_reads_every_message(folders, tmp_path) -> None:
    """DUNE (IMC 5.4.31) deserialises each message of the log and serialises it back to the
    same bytes; the counts of the types asked for are ours."""
    exe = _filter_log()
    for name, folder in folders.items():
        ours = list(read_lsf(folder))
        kinds = Counter(type(m).__name__ for m in ours)
        work = tmp_path / name
        work.mkdir()
        res = subprocess.run([str(exe), ",".join(sorted(kinds)), str(folder / "Data.lsf.gz")],
                             cwd=work, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0 and "ERROR" not in res.stderr, res.stderr
        assert f"{len(ours)} messages in" in res.stderr
        filtered = (work / "FilteredData.lsf").read_bytes()
        theirs = list(read_lsf(work / "FilteredData.lsf"))
        # filter_log starts its output with a blank EstimatedState of its own
        assert isinstance(theirs[0], imcpy.EstimatedState) and theirs[0].lat == 0.0
        assert Counter(type(m).__name__ for m in theirs[1:]) == kinds
        mine = gzip.decompress((folder / "Data.lsf.gz").read_bytes())
        assert _packets(filtered)[1:] == _packets(mine)
        # and only what was asked for
        subset = ("EstimatedState", "HistoricData", "PlanControl")
        res = subprocess.run([str(exe), ",".join(subset), str(folder / "Data.lsf.gz")],
                             cwd=work, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        got = Counter(type(m).__name__ for m in read_lsf(work / "FilteredData.lsf"))
        assert got == {k: kinds[k] + (k == "EstimatedState") for k in subset}


def _imcpy_lsf() -> types.ModuleType:
    """imcpy.lsf. Its module annotates with pandas.DataFrame at import time, so without
    pandas it does not import; its LSFReader uses no pandas, so a stand-in module serves."""
    try:
        import imcpy.lsf as lsf
        return lsf
    except NameError:
        pass
    stand_in = types.ModuleType("pandas")
    stand_in.DataFrame = object  # type: ignore[attr-defined]
    sys.modules["pandas"] = stand_in
    try:
        sys.modules.pop("imcpy.lsf", None)
        import imcpy.lsf as lsf
    finally:
        del sys.modules["pandas"]
    return lsf


def test_imcpys_lsf_reader_reads_the_log(folders) -> None:
    lsf = _imcpy_lsf()
    for folder in folders.values():
        ours = list(read_lsf(folder))
        with gzip.open(folder / "Data.lsf.gz") as fh:
            theirs = list(lsf.LSFReader.read(fh, use_index=False, save_index=False))
        assert [type(m) for m in theirs] == [type(m) for m in ours]
        assert [m.timestamp for m in theirs] == [m.timestamp for m in ours]
        historic = [m for m in theirs if isinstance(m, imcpy.HistoricData)]
        assert historic and all(len(m.data) > 0 for m in historic)


def test_the_imc_xml_opens_with_a_generic_parser(folders) -> None:
    for folder in folders.values():
        doc = xml.dom.minidom.parseString(gzip.decompress((folder / "IMC.xml.gz").read_bytes()))
        root = doc.documentElement
        assert root.tagName == "messages" and root.getAttribute("version")
        ids = {m.getAttribute("abbrev"): int(m.getAttribute("id"))
               for m in root.getElementsByTagName("message")}
        assert ids["EstimatedState"] == 350 and ids["HistoricData"] == 184
