"""The fast simulator names each step it takes before the mission runs."""

from __future__ import annotations

from auvsampler.drive.simulated import run_mission
from auvsampler.mission.scenarios import load_scenario


def test_the_steps_before_the_mission_are_named_in_order_then_the_progress_runs() -> None:
    told: list[tuple[str, object]] = []
    mission = load_scenario("default").with_overrides(duration_h=0.1)
    run_mission(mission, stage=lambda what: told.append(("stage", what)),
                progress=lambda t, end: told.append(("progress", t)))
    stages = [what for kind, what in told if kind == "stage"]
    assert stages == ["opening the data file, laying out the grid", "the pre-mission estimate",
                      ""]
    first_progress = next(k for k, (kind, _) in enumerate(told) if kind == "progress")
    assert all(kind == "progress" for kind, _ in told[first_progress:])
