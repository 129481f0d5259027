"""The planner as a ROS 2 node over DDS, its messages and transport, and the simulator bridge."""
