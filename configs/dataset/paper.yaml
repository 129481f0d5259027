# The paper's demonstration mix (Table I): 2674 trajectories over the four training families.
defaults:
  - dataset_schema
name: paper
families:
  two_rooms: 1000
  four_rooms: 700
  complex_topology: 400
  occluded_long_room: 574
