# The main job on small defaults (python -m caveat.demo, make demo).
defaults:
  - scene
  - _self_

steps: 150
out: demo_out
