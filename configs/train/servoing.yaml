# Servoing policies on a 2-core CPU (python -m caveat.train task=servoing train=servoing): train=cpu's
# recipe with batch 48 and 2000 steps, so that the policies with and without camera augmentation train
# side by side in about 20 minutes.
defaults:
  - train_schema
name: servoing
lr: 1.0e-3
grad_clip: 1.0
batch: 48
warmup_steps: 50
epochs: 1000
max_steps: 2000
segment_windows: 16
log_every: 25
val_every: 250
ckpt_every: 250
workers: 1
