# Plan selection by novelty (beyond the paper; docs/evaluation.md, "Plan selection by novelty"): the planner
# keeps its own past odometry positions and, when its usual sample leads back over them, samples
# alternatives and flies the one that leads farthest from them if it beats the usual sample by a
# margin. Two versions, compared with the paper's planner on the same trials:
# python -m caveat.eval ablation=novelty env=occluded_long_room checkpoint=caveat-small
defaults:
  - ablation_schema
name: novelty
variants:
  caveat: {planner: caveat}
  novelty: {planner: caveat, inference.novelty.enabled: true}
  # the second version: only waypoints the scan's SDF shows as free count as novel, and the
  # alternatives are rolled from the previous plan
  novelty_free_rolled: {planner: caveat, inference.novelty.enabled: true, inference.novelty.free_only: true,
                        inference.novelty.rolled: true}
