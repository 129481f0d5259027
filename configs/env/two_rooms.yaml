# Scene family two_rooms (caveat/sim/families.py); override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: two_rooms
