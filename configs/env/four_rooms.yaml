# Scene family four_rooms (caveat/sim/families.py); override its parameters with env.params.<name>=...
defaults:
  - env_schema
family: four_rooms
