"""A mission laid out in a child process (the actor's way) equals one laid out in process."""

from __future__ import annotations

import numpy as np
import pytest

from auvsampler.mission.assembly import open_mission
from auvsampler.mission.open_apart import FieldTimes, open_mission_apart
from auvsampler.mission.scenarios import load_scenario
from oceanserver import FieldFormatError


def test_the_mission_laid_out_apart_is_the_mission_laid_out_here():
    mission = load_scenario("default")
    here = open_mission(mission, 3600.0)
    apart = open_mission_apart(mission, 3600.0)
    assert isinstance(apart.field, FieldTimes)
    assert np.array_equal(apart.field.time_posix_s, here.field.time_posix_s)
    assert apart.mission == here.mission and apart.vehicles == here.vehicles
    assert apart.duration_s == here.duration_s == 3600.0
    assert np.array_equal(apart.grid.land, here.grid.land)
    for name in ("prior_c", "truth_c", "steps_c", "step_times_posix_s"):
        assert np.array_equal(getattr(apart.fields, name), getattr(here.fields, name),
                              equal_nan=True), name
    gp_here, gp_apart = here.model_builder()(), apart.model_builder()()
    assert np.array_equal(gp_here.mean_grid(), gp_apart.mean_grid(), equal_nan=True)
    here.field.close()


def test_a_bad_file_is_refused_apart_as_in_process(tmp_path):
    bad = tmp_path / "field.nc"
    bad.write_text("not netCDF")
    mission = load_scenario("default").with_overrides(data_file=str(bad))
    with pytest.raises(FieldFormatError, match="not a readable netCDF file"):
        open_mission_apart(mission)


def test_a_call_apart_returns_raises_and_warns_as_it_would_here():
    import operator
    import os
    import warnings

    from auvsampler.child_call import call_apart

    assert call_apart(operator.add, 2, 3, what="adding") == 5
    assert call_apart(print, "printed by the child", what="printing") is None  # stdout spared
    with pytest.raises(ValueError, match="invalid literal"):
        call_apart(int, "x", what="parsing")
    with pytest.warns(UserWarning, match="careful"):
        call_apart(warnings.warn, "careful", what="warning")
    with pytest.raises(RuntimeError, match="the process exiting ended with status 3"):
        call_apart(os._exit, 3, what="exiting")
