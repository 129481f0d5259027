# The main job's training (python -m caveat.demo): train=cpu's recipe on a shorter budget, about
# 15 minutes on a 2-core CPU.
defaults:
  - train_schema
name: demo
batch: 64
lr: 1.0e-3
grad_clip: 1.0
warmup_steps: 50
epochs: 1000
max_steps: 700
segment_windows: 16
log_every: 25
val_every: 175
ckpt_every: 175
