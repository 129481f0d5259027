# The paper's sizes (Sec. II-A): 512-d point and image features, 128-d pose, n_z = n_h = 512;
# the U-Net widths of diffusion_policy (256, 512, 1024). 77 M parameters.
defaults:
  - model_schema
name: paper
point_hidden: [64, 128, 256]
point_dim: 512
image_channels: [32, 64, 128]
image_dim: 512
pose_dim: 128
z_dim: 512
h_dim: 512
unet_dims: [256, 512, 1024]
action_frame: odometry  # as in the paper
