# The SDF clearance threshold below the paper's 0.5 m (docs/studies/clearance-threshold.md):
# A_test's doors are 0.80-0.88 m wide, narrower than 2 x 0.5 m, so with d_min 0.5 m guidance moves
# every waypoint in a doorway. The threshold is chosen on training families, never on a test family:
# python -m caveat.eval ablation=clearance env=complex_topology_dense checkpoint=caveat-small
defaults:
  - ablation_schema
name: clearance
variants:
  d_min_0.5: {planner: caveat, inference.guidance.d_min: 0.5}
  d_min_0.4: {planner: caveat, inference.guidance.d_min: 0.4}
  d_min_0.3: {planner: caveat, inference.guidance.d_min: 0.3}
