# Limits of the expert demonstrations (paper Sec. III-A: 0.5 m/s).
defaults:
  - flight_schema
v_max: 0.5
