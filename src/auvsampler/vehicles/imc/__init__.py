"""One vehicle's mission over IMC: the actor, its ocean-server sampler, timing, log and resume."""
