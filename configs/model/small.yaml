# Sized for CPU training and 1 Hz planning here (3.0 M parameters); the structure of the paper's model.
# Plans are diffused relative to the current pose (action_frame=local; see caveat/models/policy.py).
defaults:
  - model_schema
name: small
action_frame: local
