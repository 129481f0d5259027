# Scene family servoing (caveat/sim/servoing.py): a room with a wall-mounted tag; env.params.<name>=... overrides.
defaults:
  - env_schema
family: servoing
max_steps: 60
