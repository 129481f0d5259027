# The paper's recipe (Sec. II-C): AdamW 1e-4, betas (0.95, 0.999), eps 1e-8, wd 1e-6, cosine with
# 500 warm-up steps, batch 96, 50 epochs, EMA of the weights.
defaults:
  - train_schema
name: paper
batch: 96
epochs: 50
log_every: 100
val_every: 2000
ckpt_every: 2000
