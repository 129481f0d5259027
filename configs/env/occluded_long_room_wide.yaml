# Wide training family occluded_long_room_wide (caveat/sim/families.py, docs/simulator.md); override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: occluded_long_room_wide
