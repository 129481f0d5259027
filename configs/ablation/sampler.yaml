# DDPM-100 against DDIM-10 (the paper reports both latencies).
defaults:
  - ablation_schema
name: sampler
variants:
  ddim10: {planner: caveat, inference.sampler: ddim, inference.steps: 10}
  ddpm100: {planner: caveat, inference.sampler: ddpm}
