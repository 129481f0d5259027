# Wide training family complex_topology_wide (caveat/sim/families.py, docs/simulator.md); override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: complex_topology_wide
