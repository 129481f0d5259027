# Every A_test comparison of docs/results.md in one run: CAVEAT's default configuration (DDIM-10,
# rolling initialisation, d_min 0.5 m) flown once and paired against the expert, the random walk and
# the one-change variants of the paper's Fig. 4 (independent initialisation, d_min 1.0 m) and of the
# sampler (DDPM-100). The first variant is the reference of every paired comparison.
# python -m caveat.eval ablation=paper
defaults:
  - ablation_schema
name: paper
variants:
  caveat: {planner: caveat}
  expert: {planner: expert}
  random_walk: {planner: random_walk}
  independent: {planner: caveat, inference.rolling.enabled: false}
  d_min_1.0: {planner: caveat, inference.guidance.d_min: 1.0}
  ddpm100: {planner: caveat, inference.sampler: ddpm}
