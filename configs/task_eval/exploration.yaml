# @package _global_
# What task=exploration selects for python -m caveat.eval: the unseen test family A_test, flown on
# layouts x starts trials (protocol v2, docs/evaluation.md).
defaults:
  - /env: complex_topology_test
