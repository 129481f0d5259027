# Tag-approach expert of task=servoing (caveat/expert/servo.py); its parameters are under servoing.*.
defaults:
  - expert_schema
kind: servoing
