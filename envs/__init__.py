"""dtlab's world: scenes, geometry, battery, per-step tables, and the env interfaces."""
