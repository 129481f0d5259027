# Reference voxels of 0.1 m in the band 0.5-2.0 m above the floor (docs/simulator.md).
defaults:
  - coverage_schema
