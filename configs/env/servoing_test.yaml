# Scene family servoing_test (caveat/sim/servoing.py): a room with a wall-mounted tag; env.params.<name>=... overrides.
defaults:
  - env_schema
family: servoing_test
max_steps: 60
