# Every branch (train, log, validate, sample, checkpoint, resume) in seconds: for tests.
defaults:
  - train_schema
name: quick
batch: 8
warmup_steps: 2
epochs: 1000
max_steps: 6
segment_windows: 4
log_every: 2
val_every: 3
ckpt_every: 3
val_windows: 16
workers: 0
