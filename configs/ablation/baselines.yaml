# CAVEAT against the FUEL-style expert and a random walk (the main job's comparison).
defaults:
  - ablation_schema
name: baselines
variants:
  caveat: {planner: caveat}
  expert: {planner: expert}
  random_walk: {planner: random_walk}
