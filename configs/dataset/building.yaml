# dataset=small's four training families in its proportions, and the building families: one-storey
# floors (building) and two-storey buildings (building_2f), docs/simulator.md. A building episode ends at
# env.max_steps like every other (default 300 steps, a third of a floor); raise it to record whole
# explorations, e.g. env.max_steps=1600 (a building floor's evaluation budget, docs/evaluation.md).
defaults:
  - dataset_schema
name: building
families:
  two_rooms: 12
  four_rooms: 10
  complex_topology: 6
  occluded_long_room: 8
  building: 6
  building_2f: 3
