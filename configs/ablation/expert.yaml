# Paper Fig. 4 (e-f) and Fig. 5: CAVEAT against its demonstration-generating expert.
defaults:
  - ablation_schema
name: expert
variants:
  caveat: {planner: caveat}
  expert: {planner: expert}
