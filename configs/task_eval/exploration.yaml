# @package _global_
# What task=exploration selects for python -m caveat.eval: the paper evaluates fixed test environments
# (A_test here) from random starts.
defaults:
  - /env: complex_topology_test
env:
  scene_seed: 0
