# python -m caveat.deploy.ros2 [policy=caveat-small] [dds.domain_id=0] [dds.config=FILE.xml] [trigger=timer|odometry]
#   [topics.points=/os2/points] [topics.image=/camera/image_mono] [topics.odometry=/odom] [frame_id=odom]
defaults:
  - ros2_schema
  - _self_
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled

hydra:
  run:
    dir: .
  output_subdir: null
