# python -m caveat.deploy.sim_bridge [env=complex_topology_test] [seed=0] [steps=0] [dds.domain_id=0]
defaults:
  - sim_bridge_schema
  - sensors: default
  - flight: demo
  - coverage: default
  - env: complex_topology_test
  - _self_
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled

hydra:
  run:
    dir: .
  output_subdir: null
