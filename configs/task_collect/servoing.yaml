# @package _global_
# What task=servoing selects for python -m caveat.expert.collect: tag scenes and the tag-approach expert.
defaults:
  - /env: servoing
  - /expert: servoing
