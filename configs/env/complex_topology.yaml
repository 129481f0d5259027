# Scene family complex_topology (caveat/sim/families.py); override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: complex_topology
