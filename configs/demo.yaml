# The main job on small defaults (python -m caveat.demo, make demo): the FUEL-style expert and the
# nearest-frontier baseline explore a scene; expert demonstrations of the four training families are
# collected (dataset=demo); a model=small policy is trained (train=demo); CAVEAT is evaluated against
# the expert and a random walk on an unseen test family (eval_args). stages= runs a subset.
defaults:
  - demo_schema
  - env: four_rooms
  - sensors: default
  - flight: demo
  - coverage: default
  - expert: fuel
  - dataset: demo
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

seed: 0
workers: 2
out_dir: demo_out

hydra:
  run:
    dir: .
  output_subdir: null
