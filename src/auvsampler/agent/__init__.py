"""Vehicle agents: per-cell aggregation, the decision core, peer sharing and the IMC actor."""
