"""The ways a mission's vehicles move: kinematic (the fast simulator, a simulated clock) and
IMC (an actor per vehicle driving DUNE or the built-in vehicle, the vehicle's clock)."""
