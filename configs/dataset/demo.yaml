# The main job's demonstrations (python -m caveat.demo): six episodes of each training family.
defaults:
  - dataset_schema
name: demo
families:
  two_rooms: 6
  four_rooms: 6
  complex_topology: 6
  occluded_long_room: 6
