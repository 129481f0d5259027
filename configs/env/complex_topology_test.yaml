# Scene family complex_topology_test (caveat/sim/families.py); override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: complex_topology_test
