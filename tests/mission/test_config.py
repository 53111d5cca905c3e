"""Mission files: the shipped scenarios load, bad files name the bad key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from auvsampler.mission.config import ConfigError, mission_to_toml
from auvsampler.mission.config_parse import load_mission
from auvsampler.mission.scenarios import load_scenario, scenario_names

TOP = 'name = "mini"\n'
VEHICLE = '''
[[vehicles]]
name = "a"
start_cell = [0, 0]
'''
MINIMAL = TOP + VEHICLE


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "mission.toml"
    p.write_text(text)
    return p


def test_every_named_scenario_is_shipped() -> None:
    names = scenario_names()
    expected = ["default", *(f"thesis-sim{k:02d}" for k in range(1, 13)),
                "lawnmower", "one-vehicle", "no-comms"]
    assert names[: len(expected)] == expected
    for name in names:
        mission = load_scenario(name)
        assert mission.name == name
        assert mission.vehicles


def test_minimal_file_gets_defaults(tmp_path: Path) -> None:
    m = load_mission(write(tmp_path, MINIMAL))
    assert m.duration_h == 13.0 and m.grid.nx == 50 and m.grid.cell_size_m == 200.0
    assert m.communication.mode == "perfect" and math.isinf(m.communication.range_m)
    assert m.communication.relay and m.communication.relay_after_periods == 3.0
    assert m.vehicle("a").speed_m_s == 1.6
    assert m.planner_config(m.vehicle("a")).noise_var_c2 == m.gp.noise_var_c2


def test_resolved_config_round_trips(tmp_path: Path) -> None:
    m = load_scenario("thesis-sim06")
    text = mission_to_toml(m)
    again = load_mission(write(tmp_path, text))
    assert again.name == m.name
    for a, b in zip(m.vehicles, again.vehicles, strict=True):
        assert m.planner_config(a) == again.planner_config(b)
    assert again.gp == m.gp and again.communication == m.communication
    quiet = m.with_setting("communication.relay", False)
    assert not load_mission(write(tmp_path, mission_to_toml(quiet))).communication.relay


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        ("[communication]\nmode = 'radio'\n", "communication.mode"),
        ("[communication]\nloss_probability = 1.5\n", "communication.loss_probability"),
        ("[communication]\nrelay = 'yes'\n", "communication.relay"),
        ("[communication]\nrelay_after_periods = 0\n", "communication.relay_after_periods"),
        ("[grid]\ncell_size_m = -5\n", "grid.cell_size_m"),
        ("[grid]\nnxx = 5\n", "grid.nxx"),
        ("colour = 'red'\n", "colour"),
        ("[planner]\nobjective = 'maxx'\n", "planner.objective"),
        ("[gp]\nrange_m = -3\n", "range_m"),
        ("duration_h = 'long'\n", "duration_h"),
    ],
)
def test_bad_key_is_named(tmp_path: Path, extra: str, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.")):
        load_mission(write(tmp_path, TOP + extra + VEHICLE))


def test_bad_vehicle_entries_are_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"vehicles\[0\]\.start_cell"):
        load_mission(write(tmp_path, '[[vehicles]]\nname = "a"\nstart_cell = [0, 99]\n'))
    with pytest.raises(ConfigError, match=r"vehicles\[0\]\.start_cell is missing"):
        load_mission(write(tmp_path, '[[vehicles]]\nname = "a"\n'))
    with pytest.raises(ConfigError, match="repeated"):
        load_mission(write(tmp_path, MINIMAL + VEHICLE))
    for bad in ("b\u00e5t", "a,b", "a/b"):  # names travel over IMC in ASCII state messages
        with pytest.raises(ConfigError, match=r"vehicles\[0\]\.name must be"):
            load_mission(write(tmp_path, f'[[vehicles]]\nname = "{bad}"\nstart_cell = [0, 0]\n'))
    with pytest.raises(ConfigError, match="planner"):
        load_mission(write(tmp_path, MINIMAL + "[vehicles.planner]\nkappa = 'x'\n"))


def test_unreadable_files_are_reported(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        load_mission(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_mission(write(tmp_path, "name = \n"))
    with pytest.raises(ConfigError, match="no built-in scenario"):
        load_scenario("thesis-sim99")


def test_with_setting_validates_and_applies_to_the_fleet() -> None:
    m = load_scenario("thesis-sim06")
    v = m.with_setting("planner.peer_exclusion_from_iteration", 5)
    assert all(v.planner_config(x).peer_exclusion_from_iteration == 5 for x in v.vehicles)
    assert m.planner_config(m.vehicles[1]).peer_exclusion_from_iteration == 2
    lossy = m.with_setting("communication.loss_probability", 0.5)
    assert lossy.communication.loss_probability == 0.5
    assert m.with_overrides(seed=7).with_setting("duration_h", 2.0).seed == 7
    with pytest.raises(ConfigError, match="communication.loss_probability"):
        m.with_setting("communication.loss_probability", 2.0)
    with pytest.raises(ConfigError, match="cannot set"):
        m.with_setting("colour", 1)
