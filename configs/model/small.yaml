# Sized for CPU training and 1 Hz planning here (3.0 M parameters); the structure of the paper's model.
defaults:
  - model_schema
name: small
