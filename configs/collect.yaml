# python -m caveat.expert.collect [task=exploration|servoing] env=four_rooms episodes=N seed=S workers=K out=PATH [runner=ray] [dataset=paper]
defaults:
  - collect_schema
  - sensors: default
  - flight: demo
  - coverage: default
  - dataset: none
  - _self_
  - task: exploration
  - optional task_collect: ${task}
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled

sensors:
  camera:
    width: 160
    height: 100

hydra:
  run:
    dir: .
  output_subdir: null
