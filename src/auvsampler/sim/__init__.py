"""Simulation: the fast kinematic simulator, link models, scenarios and the IMC vehicle."""
