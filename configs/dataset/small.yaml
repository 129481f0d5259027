# A small mix of the four training families, for CPU-scale experiments.
defaults:
  - dataset_schema
name: small
families:
  two_rooms: 12
  four_rooms: 10
  complex_topology: 6
  occluded_long_room: 8
