# About 4x model=small (11.1 M parameters against 3.0 M; the paper's widths for the encoders, the GRU and
# z/h, a U-Net of [64, 128, 256]): the capacity study of issue 39 (docs/studies/information-bound.md).
defaults:
  - model_schema
name: medium
point_hidden: [64, 128, 256]
point_dim: 512
image_channels: [32, 64, 64]
image_dim: 512
pose_dim: 128
z_dim: 512
h_dim: 512
unet_dims: [64, 128, 256]
action_frame: local
