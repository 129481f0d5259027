# task=servoing: the policies trained without and with camera augmentation (checkpoints.plain,
# checkpoints.augmented) under held-out camera degradations, stronger than the training maxima
# (train.augment: blur sigma 1.5 px, noise 0.05, |k1| 0.3; images are 160 x 100), and the expert's
# ground-truth approach on the same starts.
# python -m caveat.eval task=servoing ablation=degradation [checkpoints.plain=RUN] [checkpoints.augmented=RUN]
defaults:
  - ablation_schema
name: degradation
variants:
  expert: {planner: expert}  # the ground-truth reference (no camera)
  plain_clean: {policy: plain}
  augmented_clean: {policy: augmented}
  plain_blur: {policy: plain, degrade.gaussian_blur: 2.5}
  augmented_blur: {policy: augmented, degrade.gaussian_blur: 2.5}
  plain_noise: {policy: plain, degrade.noise: 0.1}
  augmented_noise: {policy: augmented, degrade.noise: 0.1}
  plain_distortion: {policy: plain, degrade.distortion: 0.45}
  augmented_distortion: {policy: augmented, degrade.distortion: 0.45}
