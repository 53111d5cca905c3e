"""Mission files written by the package read back exactly and look hand-written."""

from __future__ import annotations

import math
import tomllib

import pytest

from auvsampler.mission.config import mission_to_dict, mission_to_toml
from auvsampler.mission.config_parse import load_mission
from auvsampler.mission.scenarios import load_scenario, scenario_names
from auvsampler.mission.toml_text import dumps


@pytest.mark.parametrize("name", scenario_names())
def test_every_scenario_round_trips(name, tmp_path):
    mission = load_scenario(name)
    text = mission_to_toml(mission)
    assert tomllib.loads(text) == mission_to_dict(mission)
    path = tmp_path / "m.toml"
    path.write_text(text)
    assert mission_to_dict(load_mission(path)) == mission_to_dict(mission)
    assert "[\n" not in text and "[vehicles.planner.mix]" not in text


def test_values_keys_and_nesting():
    doc = {"a": 1, "b": [1.5, math.inf], "s": 'say "hi"\n', "odd key": True,
           "t": {"x": [], "e": {}, "u": {"v": -math.inf}},
           "rows": [{"n": "a", "p": {"q": 0}}, {"n": "b"}]}
    text = dumps(doc)
    back = tomllib.loads(text)
    assert back == doc
    assert "b = [1.5, inf]" in text and "e = {}" in text
