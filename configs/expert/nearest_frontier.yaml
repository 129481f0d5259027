# Classic nearest-frontier baseline (Yamauchi 1997) on the same map.
defaults:
  - expert_schema
kind: nearest_frontier
