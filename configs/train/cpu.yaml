# A model=small policy in about 35 minutes on a 2-core CPU (about 1.4 s per step of 64 windows):
# the paper's AdamW at a 10x learning rate with gradient clipping, a smaller batch, and a step
# budget instead of 50 epochs (at the paper's 1e-4 the validation samples were still 2.4 m from the
# expert's plans after 500 steps, against 1.7 m at 1e-3; see docs/studies/development.md).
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
