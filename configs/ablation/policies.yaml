# task=servoing: the expert and the two servoing policies (checkpoints.plain, checkpoints.augmented) on
# clean images, e.g. on the training family: python -m caveat.eval task=servoing env=servoing ablation=policies
defaults:
  - ablation_schema
name: policies
variants:
  expert: {planner: expert}
  plain: {policy: plain}
  augmented: {policy: augmented}
