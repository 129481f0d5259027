# @package _global_
# What task=exploration selects for python -m caveat.expert.collect (the task's defaults; override freely).
defaults:
  - /env: four_rooms
  - /expert: fuel
