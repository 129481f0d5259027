# Paper Fig. 4 (a-b): independent Gaussian initialisation against rolling initialisation.
defaults:
  - ablation_schema
name: rolling
variants:
  independent: {planner: caveat, inference.rolling.enabled: false}
  rolling: {planner: caveat, inference.rolling.enabled: true}
