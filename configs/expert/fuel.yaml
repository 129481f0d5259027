# FUEL-style frontier explorer (caveat/expert/explorers.py); every field of ExpertConfig can be set here.
defaults:
  - expert_schema
kind: fuel
