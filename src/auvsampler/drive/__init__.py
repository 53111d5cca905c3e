"""Missions driven end to end: the fast simulator and the IMC actor, each a mission runner
given its vehicles, sensor, clock and carrier."""
