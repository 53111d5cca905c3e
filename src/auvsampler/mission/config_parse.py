"""Reading a mission file, under the module name its callers import it by: :func:`load_mission`
and :func:`mission_from_dict` live in :mod:`auvsampler.mission.config` beside the
:class:`~auvsampler.mission.config.MissionConfig` they make (whose ``with_setting`` reads the
edited document again).
"""

from auvsampler.mission.config import load_mission, mission_from_dict

__all__ = ["load_mission", "mission_from_dict"]
