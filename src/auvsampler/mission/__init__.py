"""The mission: its configuration laid out once (fields, per-vehicle settings, seed streams),
metrics and summaries, whichever vehicles drive it."""
