# A model=small policy in about 30 minutes on a 2-core CPU (about 1.2 s per step of 64 windows):
# the paper's AdamW at a 10x learning rate with gradient clipping, a smaller batch, and a step
# budget instead of 50 epochs (at the paper's 1e-4, 500 steps left the samples no better than
# hovering; see docs/policy.md).
defaults:
  - train_schema
name: cpu
lr: 1.0e-3
grad_clip: 1.0
batch: 64
warmup_steps: 100
epochs: 1000
max_steps: 1500
segment_windows: 16
log_every: 25
val_every: 250
ckpt_every: 250
