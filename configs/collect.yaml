# python -m caveat.expert.collect env=four_rooms episodes=N seed=S workers=K out=PATH [runner=ray] [dataset=paper]
defaults:
  - collect_schema
  - env: four_rooms
  - sensors: default
  - flight: demo
  - coverage: default
  - expert: fuel
  - dataset: none
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

sensors:
  camera:
    width: 160
    height: 100

hydra:
  run:
    dir: .
  output_subdir: null
