# Escape from a loop (beyond the paper; docs/evaluation.md, "Escape from a loop"): once the planner's own
# odometry shows a loop (15 m flown, ending within 2 m of where it began), it flies the next 8 steps by
# selection among fresh samples of the policy, away from the positions of its last 400 steps; compared
# with the paper's planner on the same trials:
# python -m caveat.eval ablation=escape env=occluded_long_room checkpoint=caveat-small
defaults:
  - ablation_schema
name: escape
variants:
  caveat: {planner: caveat}
  escape: {planner: caveat, inference.escape.enabled: true}
