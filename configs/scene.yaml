# Scene tools: python -m caveat.sim.render | caveat.sim.export | caveat.sim.watch, and the demo.
defaults:
  - scene_tool_schema
  - env: four_rooms
  - sensors: default
  - flight: demo
  - coverage: default
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

seed: 0

hydra:
  run:
    dir: .
  output_subdir: null
