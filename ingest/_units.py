"""Length units a recording may be in, and their size in metres."""

UNIT_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
