"""The DUNE configuration writer and `auvsampler dune-config`, against a stand-in etc folder
(no DUNE needed; tests/imc/test_imc_dune.py starts a real one from the same writer)."""

from __future__ import annotations

import os
import shlex
from pathlib import Path

import pytest

from auvsampler.cli import main
from auvsampler.imc.dune_config import (
    DuneConfigError,
    dune_executable,
    find_etc_dir,
    imc_addresses,
    write_dune_config,
)
from auvsampler.imc.messages import vehicle_imc_id

ADDRESSES = """\
# Automatically generated, do not edit.
[IMC Addresses]
announce             = 0x0000
lauv-xplore-1        = 0x001E
lauv-simulator-1     = 0x00D1
apdr-1               = 0x00D2
"""


@pytest.fixture
def etc(tmp_path) -> Path:
    """The parts of DUNE's etc folder the writer reads."""
    root = tmp_path / "dune-src" / "etc"
    (root / "common").mkdir(parents=True)
    (root / "auv").mkdir()
    (root / "simulation").mkdir()
    (root / "common" / "imc-addresses.ini").write_text(ADDRESSES)
    (root / "lauv-simulator-1.ini").write_text(
        "[Require auv/basic.ini]\n\n[General]\nVehicle                 = lauv-simulator-1\n")
    return root


def _ini(config) -> str:
    return (config.folder / f"{config.name}.ini").read_text()


def test_the_base_vehicle_gets_the_overrides_and_the_links(etc, tmp_path):
    config = write_dune_config(etc, tmp_path / "cfg")
    text = _ini(config)
    assert config.vehicle == "lauv-simulator-1" and config.imc_id == 0x00D1
    assert config.name == "auvsampler-lauv-simulator-1" and config.udp_port is None
    assert text.startswith("[Require dune-etc/lauv-simulator-1.ini]\n")
    for line in ("Enable Multicast = 0", "Enable Broadcast = 0", "Enable Loopback = 1",
                 "[Transports.HTTP]\nEnabled = Never", "[Simulators.AcousticModem]",
                 "[Transports.Logging]\nEnabled = Never"):
        assert line in text
    assert "[General]" not in text and "[IMC Addresses]" not in text
    assert "[Transports.UDP]" not in text
    assert (config.folder / "dune-etc").resolve() == etc.resolve()
    assert (config.folder / "simulation").resolve() == (etc / "simulation").resolve()
    assert config.command("/opt/dune/build/dune") == [
        "/opt/dune/build/dune", "-d", str(config.folder), "-c", "auvsampler-lauv-simulator-1",
        "-p", "Simulation"]
    assert Path(config.command()[2]).is_absolute()


def test_a_second_vehicle_gets_a_name_an_address_and_a_port_of_its_own(etc, tmp_path):
    first = write_dune_config(etc, tmp_path / "cfg", udp_port=6002)
    second = write_dune_config(etc, tmp_path / "cfg", vehicle="lauv-simulator-2", udp_port=6003)
    text = _ini(second)
    assert second.imc_id == vehicle_imc_id("lauv-simulator-2")  # as vehicle-sim's
    assert second.imc_id not in imc_addresses(etc).values()
    assert "[General]\nVehicle = lauv-simulator-2\n" in text
    assert f"[IMC Addresses]\nlauv-simulator-2 = 0x{second.imc_id:04X}\n" in text
    assert "[Transports.UDP]\nLocal Port = 6003\n" in text
    assert "Local Port = 6002" in _ini(first)  # both in one folder, the first one kept
    assert sorted(p.name for p in (tmp_path / "cfg").iterdir()) == [
        "auvsampler-lauv-simulator-1.ini", "auvsampler-lauv-simulator-2.ini", "dune-etc",
        "simulation"]


def test_addresses_from_the_table_or_given(etc, tmp_path):
    assert write_dune_config(etc, tmp_path / "a", vehicle="apdr-1").imc_id == 0x00D2
    given = write_dune_config(etc, tmp_path / "b", vehicle="lauv-simulator-2", imc_id=0x00D3)
    assert "lauv-simulator-2 = 0x00D3" in _ini(given)
    moved = write_dune_config(etc, tmp_path / "c", imc_id=0x00D4)  # the base's, moved
    assert "[General]\nVehicle = lauv-simulator-1" in _ini(moved)
    assert "lauv-simulator-1 = 0x00D4" in _ini(moved)
    logged = write_dune_config(etc, tmp_path / "d", logging=True)
    assert "[Transports.Logging]" not in _ini(logged)
    assert imc_addresses(etc) == {"announce": 0, "lauv-xplore-1": 0x1E,
                                  "lauv-simulator-1": 0xD1, "apdr-1": 0xD2}


@pytest.mark.parametrize("kwargs,what,fragment", [
    ({"vehicle": "lauv-simulator-2", "imc_id": 0x00D2}, "imc_id", "belongs to apdr-1"),
    ({"imc_id": 0xFFFF}, "imc_id", "outside"),
    ({"vehicle": "two words"}, "vehicle", "vehicle name"),
    ({"base": "no-such-config"}, "base", "no configuration 'no-such-config'"),
    ({"base": "../etc/lauv-simulator-1"}, "base", "no configuration"),
    ({"udp_port": 70000}, "udp_port", "outside"),
])
def test_bad_arguments_are_refused_before_anything_is_written(etc, tmp_path, kwargs, what,
                                                              fragment):
    with pytest.raises(DuneConfigError, match=fragment) as err:
        write_dune_config(etc, tmp_path / "cfg", **kwargs)
    assert err.value.what == what
    assert not (tmp_path / "cfg").exists()


def test_a_folder_that_is_not_dunes_or_not_ours(etc, tmp_path):
    with pytest.raises(DuneConfigError, match="not DUNE's etc folder") as err:
        write_dune_config(etc / "auv", tmp_path / "cfg")
    assert err.value.what == "etc_dir"
    (tmp_path / "file").write_text("x")
    with pytest.raises(DuneConfigError, match="is a file") as err:
        write_dune_config(etc, tmp_path / "file")
    assert err.value.what == "folder"
    other = tmp_path / "other"
    (other / "dune-etc").parent.mkdir()
    (other / "dune-etc").symlink_to(tmp_path)
    with pytest.raises(DuneConfigError, match="points at") as err:
        write_dune_config(etc, other)
    assert err.value.what == "folder" and sorted(os.listdir(other)) == ["dune-etc"]
    plain = tmp_path / "plain"
    (plain / "simulation").mkdir(parents=True)
    with pytest.raises(DuneConfigError, match="not a symlink"):
        write_dune_config(etc, plain)
    assert sorted(os.listdir(plain)) == ["simulation"]


def _fake_build(tmp_path: Path, etc: Path) -> Path:
    build = tmp_path / "build"
    build.mkdir()
    exe = build / "dune"
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    (build / "CMakeCache.txt").write_text(f"CMAKE_HOME_DIRECTORY:INTERNAL={etc.parent}\n")
    return exe


def test_dune_is_found_from_its_build_folder(etc, tmp_path):
    exe = _fake_build(tmp_path, etc)
    assert dune_executable(exe.parent) == exe and dune_executable(exe) == exe
    assert find_etc_dir(exe) == etc
    (exe.parent / "CMakeCache.txt").unlink()
    assert find_etc_dir(exe) is None
    exe.chmod(0o644)
    with pytest.raises(DuneConfigError, match="no executable dune") as err:
        dune_executable(exe.parent)
    assert err.value.what == "executable"


def test_the_command_writes_the_folder_and_prints_how_to_start_dune(etc, tmp_path, capsys):
    exe = _fake_build(tmp_path, etc)
    out = tmp_path / "cfg"
    code = main(["dune-config", "--dune", str(exe.parent), "--out", str(out), "--vehicle",
                 "lauv-simulator-2", "--udp-port", "6003"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    argv = shlex.split(captured.out)
    assert argv == [str(exe), "-d", str(out.absolute()), "-c", "auvsampler-lauv-simulator-2",
                    "-p", "Simulation"]
    assert "unshare -n" in captured.err and "(IMC 0x095C)" in captured.err
    assert "Local Port = 6003" in (out / "auvsampler-lauv-simulator-2.ini").read_text()
    code = main(["dune-config", "--etc", str(etc), "--out", str(out)])
    assert code == 0 and shlex.split(capsys.readouterr().out)[0] == "dune"


@pytest.mark.parametrize("argv,fragment", [
    (["--etc", "{etc}", "--vehicle", "lauv-simulator-2", "--imc-id", "0xD1"],
     "--imc-id: IMC id 0x00D1 belongs to lauv-simulator-1"),
    (["--etc", "{etc}", "--base", "lauv-xplore-9"], "--base: no configuration"),
    (["--etc", "{etc}", "--vehicle", "a/b"], "--vehicle: vehicle name"),
    (["--etc", "{etc}/auv"], "--etc: "),
    (["--dune", "{tmp}"], "--dune "),
])
def test_the_command_answers_bad_input_in_one_line(etc, tmp_path, capsys, argv, fragment):
    argv = [a.format(etc=etc, tmp=tmp_path) for a in argv]
    code = main(["dune-config", "--out", str(tmp_path / "cfg"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith("auvsampler dune-config: error: ") and fragment in err
    assert not (tmp_path / "cfg").exists()
