# python -m caveat.train [task=exploration|servoing] [model=small|paper] [train=cpu|paper|quick] [data=[FILES_OR_DIRS]] [resume=true]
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
  output_subdir: null
