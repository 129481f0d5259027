# Scene family building_test (caveat/sim/families.py, docs/simulator.md); its evaluations' caps scale with the scene (budget=auto).
# Override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: building_test
