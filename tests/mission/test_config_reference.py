"""One way to declare a setting: a mission-file key is one dataclass field, from which it is read,
checked, written back and documented; a table a file leaves out is the default scenario's."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from auvsampler.mission import keys
from auvsampler.mission.config import (
    CommunicationConfig,
    ConfigError,
    mission_from_dict,
    mission_to_toml,
)
from auvsampler.mission.reference import key_tables, with_key_tables
from auvsampler.mission.scenarios import load_scenario
from auvsampler.settings import setting, setting_fields

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "configuration.md"
VEHICLES = [{"name": "a", "start_cell": [0, 0]}, {"name": "b", "start_cell": [0, 49]}]


def test_the_configuration_page_lists_the_keys_the_dataclasses_declare():
    page = PAGE.read_text(encoding="utf-8")
    assert with_key_tables(page) == page, (
        "docs/configuration.md is not current: run python -m auvsampler.mission.reference "
        "docs/configuration.md")
    res = subprocess.run([sys.executable, "-m", "auvsampler.mission.reference", str(PAGE),
                          "--check"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_every_key_says_what_it_means():
    undocumented = [f"{table}.{s.key}" for table, cls in keys.TABLES.items()
                    for s in setting_fields(cls) if not s.meta.doc]
    assert not undocumented, f"declare these keys with setting(..., doc=...): {undocumented}"


def test_a_field_declared_plainly_is_still_a_key(monkeypatch):
    plain = dataclasses.make_dataclass("PlainCommunication", [("beacon_count", int, 3)],
                                       bases=(CommunicationConfig,), frozen=True)
    monkeypatch.setitem(keys.TABLES, "communication", plain)
    assert mission_from_dict({"communication": {"beacon_count": 5},
                              "vehicles": VEHICLES}).communication.beacon_count == 5
    with pytest.raises(ConfigError, match=r"communication\.beacon_count must be a whole number"):
        mission_from_dict({"communication": {"beacon_count": 1.5}, "vehicles": VEHICLES})


def test_a_page_without_the_markers_is_refused_in_one_line(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# no tables here\n")
    res = subprocess.run([sys.executable, "-m", "auvsampler.mission.reference", str(page)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "markers are missing" in res.stderr
    assert page.read_text() == "# no tables here\n"


def test_a_communication_key_is_one_field(monkeypatch):
    # the one edit: a field of the [communication] dataclass
    beacon = dataclasses.make_dataclass(
        "BeaconCommunication",
        [("beacon_interval_s", float,
          setting(60.0, above=0, doc="Time between two position beacons."))],
        bases=(CommunicationConfig,), frozen=True)
    monkeypatch.setitem(keys.TABLES, "communication", beacon)

    raw = {"communication": {"beacon_interval_s": 30}, "vehicles": VEHICLES}
    mission = mission_from_dict(raw)
    assert mission.communication.beacon_interval_s == 30.0          # parsed, as a float
    assert mission_from_dict({"vehicles": VEHICLES}).communication.beacon_interval_s == 60.0
    written = tomllib.loads(mission_to_toml(mission))["communication"]
    assert written["beacon_interval_s"] == 30.0                      # written back
    with pytest.raises(ConfigError, match=r"communication\.beacon_interval_s must be > 0"):
        mission_from_dict({"communication": {"beacon_interval_s": -1}, "vehicles": VEHICLES})
    with pytest.raises(ConfigError, match=r"communication\.beacon_interval_s must be a number"):
        mission_from_dict({"communication": {"beacon_interval_s": "often"},
                           "vehicles": VEHICLES})
    row = next(line for line in key_tables().splitlines() if "`beacon_interval_s`" in line)
    assert "`60.0`" in row and "| s |" in row and "> 0" in row               # documented
    assert "position beacons" in row


def test_an_unknown_key_names_what_its_table_takes():
    with pytest.raises(ConfigError) as info:
        mission_from_dict({"communication": {"beacon": 1}, "vehicles": VEHICLES})
    assert "communication.beacon" in str(info.value) and "relay_after_periods" in str(info.value)


def test_tables_left_out_are_the_default_scenario_s():
    default = load_scenario("default")
    bare = mission_from_dict({"vehicles": VEHICLES})
    assert bare.gp == default.gp
    assert bare.gp.learning == "online" and bare.gp.kernel == "matern32"
    planners = [bare.planner_config(v) for v in bare.vehicles]
    assert planners == [default.planner_config(v) for v in default.vehicles]
    assert planners[0].planner == "sweep"
    # a table the file writes is its own: its keys left out take their fallbacks
    own = mission_from_dict({"gp": {"range_m": 3000.0}, "planner": {"planner": "greedy"},
                             "vehicles": VEHICLES})
    assert own.gp.learning == "off" and own.gp.kernel == "exponential"
    assert own.planner_config(own.vehicles[0]).partition == "none"
    # the resolved configuration says what was used, and reads back to the same mission
    again = mission_from_dict(tomllib.loads(mission_to_toml(bare)))
    assert again.gp == bare.gp
    assert [again.planner_config(v) for v in again.vehicles] == planners
