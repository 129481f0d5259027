# python -m caveat.train [model=small|paper] [train=cpu|paper|quick] [data=[FILES_OR_DIRS]] [resume=true]
defaults:
  - train_schema
  - model: small
  - train: cpu
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

hydra:
  run:
    dir: .
  output_subdir: null
