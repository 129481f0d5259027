# The main job on small defaults (python -m caveat.demo, make demo): the FUEL-style expert and the
# nearest-frontier baseline explore a scene, then a small demonstration set is collected.
defaults:
  - demo_schema
  - env: four_rooms
  - sensors: default
  - flight: demo
  - coverage: default
  - expert: fuel
  - dataset: none
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

seed: 0
episodes: 2
out_dir: demo_out

hydra:
  run:
    dir: .
  output_subdir: null
