# OS-2 32 x 1024 (policy input after FPS to 1024 points), forward LiDAR 90 x 60 deg / 5 m,
# forward camera rendered at 640 x 400 and resized to 160 x 100.
defaults:
  - sensors_schema
