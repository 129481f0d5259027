# @package _global_
# What task=servoing selects for python -m caveat.eval: unseen tag scenes (a new layout, tag placement and
# start per trial) and the two policies of the degradation sweep (ablation=degradation), trained with
# python -m caveat.train task=servoing run_dir=runs/servoing/plain
# python -m caveat.train task=servoing run_dir=runs/servoing/augmented train.augment.enabled=true
defaults:
  - /env: servoing_test
layout_seeds: trial  # every trial draws its own layout, tag placement and start from its seed
stall_steps: 30  # servoing stalls when the UAV moved less than stall_move m over stall_steps steps
stall_move: 1.0
checkpoints:
  plain: runs/servoing/plain
  augmented: runs/servoing/augmented
