"""Every test runs with a stand-in IMC.xml (``$AUVSAMPLER_IMC_XML``): an actor never fetches
imcpy's from the network. Tests of the fetch itself unset it. The quality benchmark's helpers
(``benchmarks/quality_*.py``) are importable by their names, as the benchmark imports them.

The tests live in rooms, one folder per part of auvsampler (``gp/``, ``planner/``, ``agent/``,
``actor/``, ``imc/``, ``mission/``, ``outputs/``, ``oceanserver/``, ``benchmarks/``,
``project/``); the helpers they share (``ocean_variants.py``, ...) and ``data/`` stay here, and
a test module of one room is importable from another by its name."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from imc_xml_support import fake_imc_xml

from auvsampler.imc.imc_spec import IMC_XML_ENV

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
sys.path[1:1] = [str(room) for room in sorted(Path(__file__).resolve().parent.iterdir())
                 if room.is_dir() and any(room.glob("test_*.py"))]


@pytest.fixture(scope="session", autouse=True)
def stand_in_imc_xml(tmp_path_factory):
    path = tmp_path_factory.mktemp("imc") / "IMC.xml"
    path.write_bytes(fake_imc_xml())
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(IMC_XML_ENV, str(path))
        yield path
