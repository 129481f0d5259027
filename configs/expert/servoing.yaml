# Tag-approach expert of task=servoing (caveat/expert/tag_approach.py); its parameters are under servoing.*.
defaults:
  - expert_schema
kind: servoing
