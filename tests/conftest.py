"""Every test runs with a stand-in IMC.xml (``$AUVSAMPLER_IMC_XML``): an actor never fetches
imcpy's from the network. Tests of the fetch itself unset it."""

from __future__ import annotations

import pytest
from imc_xml_support import fake_imc_xml

from auvsampler.imc.imc_spec import IMC_XML_ENV


@pytest.fixture(scope="session", autouse=True)
def stand_in_imc_xml(tmp_path_factory):
    path = tmp_path_factory.mktemp("imc") / "IMC.xml"
    path.write_bytes(fake_imc_xml())
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(IMC_XML_ENV, str(path))
        yield path
