# Scene family occluded_long_room_test (caveat/sim/families.py); override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: occluded_long_room_test
