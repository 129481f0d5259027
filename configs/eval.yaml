# python -m caveat.eval [task=exploration|servoing] [env=complex_topology_test] [planner=caveat|expert|nearest_frontier|random_walk]
#   [ablation=rolling|sdf|expert|sampler|baselines] [trials=N] [seed=S] [checkpoint=PATH] [out_dir=DIR] [runner=ray]
defaults:
  - eval_schema
  - sensors: default
  - flight: demo
  - coverage: default
  - expert: fuel
  - ablation: none
  - _self_
  - task: exploration
  - optional task_eval: ${task}
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled

hydra:
  run:
    dir: .
  sweep:  # -m: one folder per job (caveat/common/sweep.py), and a summary table of the sweep
    dir: multirun/${now:%Y%m%d-%H%M%S}
    subdir: ${hydra.job.num}
  callbacks:
    sweep_summary:
      _target_: caveat.common.sweep.SweepSummary
  output_subdir: null
