# FUEL-style frontier explorer (caveat/expert/planner.py); every field of ExpertConfig can be set here.
defaults:
  - expert_schema
kind: fuel
