# python -m caveat.train [task=exploration|servoing] [model=small|medium|paper] [train=cpu|paper|quick] [data=[FILES_OR_DIRS]] [resume=true]
defaults:
  - train_schema
  - model: small
  - train: cpu
  - _self_
  - task: exploration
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
