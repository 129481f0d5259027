# Scene family building_2f (caveat/sim/families.py, docs/simulator.md): two storeys; its evaluations' caps scale with
# the scene (budget=auto). Override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: building_2f
