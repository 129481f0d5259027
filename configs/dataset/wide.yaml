# The layout-diversity lever (docs/simulator.md, "Wide training families"): the four training families
# with widened ranges that avoid the test ranges, and free-standing panels in every family, in the
# proportions of dataset=small. Episodes are longer in these larger scenes; the counts are chosen so the
# recorded steps match dataset=small's (3,891) within a few per cent (docs/studies/equal-budget-arms.md).
defaults:
  - dataset_schema
name: wide
families:
  two_rooms_wide: 9
  four_rooms_wide: 8
  complex_topology_wide: 5
  occluded_long_room_wide: 6
