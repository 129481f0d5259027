# A model=small policy in about 30 minutes on a 2-core CPU (about 1.2 s per step of 64 windows):
# the paper's optimiser, a smaller batch, a step budget instead of 50 epochs.
defaults:
  - train_schema
name: cpu
batch: 64
warmup_steps: 100
epochs: 1000
max_steps: 1500
segment_windows: 16
log_every: 25
val_every: 250
ckpt_every: 500
