# Wide training family four_rooms_wide (caveat/sim/families.py, docs/simulator.md); override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: four_rooms_wide
