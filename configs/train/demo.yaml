# The main job's training (python -m caveat.demo): train=cpu's recipe on a shorter budget, 600 steps
# of 64 windows cut in segments of 32 (train=cpu: 16; each observation encoded once serves more windows),
# about 7 minutes on a 2-core CPU (docs/benchmarks.md, "The main job").
defaults:
  - train_schema
name: demo
batch: 64
lr: 1.0e-3
grad_clip: 1.0
warmup_steps: 50
epochs: 1000
max_steps: 600
segment_windows: 32
log_every: 25
val_every: 175
ckpt_every: 175
