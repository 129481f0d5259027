# python -m caveat.eval [env=complex_topology_test] [planner=caveat|expert|nearest_frontier|random_walk]
#   [ablation=rolling|sdf|expert|sampler|baselines] [trials=N] [seed=S] [checkpoint=PATH] [out_dir=DIR] [runner=ray]
defaults:
  - eval_schema
  - env: complex_topology_test
  - sensors: default
  - flight: demo
  - coverage: default
  - expert: fuel
  - ablation: none
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

env:
  scene_seed: 0  # the paper evaluates fixed test environments from random starts

hydra:
  run:
    dir: .
  output_subdir: null
