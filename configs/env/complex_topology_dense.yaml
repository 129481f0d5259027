# Dense training family complex_topology_dense (caveat/sim/families.py, docs/simulator.md); override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: complex_topology_dense
