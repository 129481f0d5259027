# Paper Fig. 4 (c-d): SDF clearance threshold d_min 0.5 m against 1.0 m.
defaults:
  - ablation_schema
name: sdf
variants:
  d_min_0.5: {planner: caveat, inference.guidance.d_min: 0.5}
  d_min_1.0: {planner: caveat, inference.guidance.d_min: 1.0}
