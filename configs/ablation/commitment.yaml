# How firmly each plan keeps the last one (beyond the paper; docs/studies/v18-rolling-commitment.md):
# the rolling initialisation's N_fixed and noise amplitudes (Eq. 2). The paper's setting (N_fixed 3,
# amplitudes 0.1 / 0.325 / 0.55 / 0.775, the last waypoint fresh) is the `caveat` variant of every other
# ablation; `firm` keeps two more shifted waypoints, `loose` two fewer:
# python -m caveat.eval ablation=commitment env=occluded_long_room checkpoint=caveat-small
defaults:
  - ablation_schema
name: commitment
variants:
  firm: {planner: caveat, inference.rolling.n_fixed: 5, inference.rolling.amplitudes: [0.1, 0.325]}
  loose: {planner: caveat, inference.rolling.n_fixed: 1}
