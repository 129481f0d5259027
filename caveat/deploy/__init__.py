"""Deployment (docs/deployment.md): what a lab plugs into its UAV. ``ros2``: the planner as a ROS 2 node
over DDS and the simulator bridge; ``export``: the policy as ONNX graphs for ``inference.backend=onnx``;
``trajectory``: the tracker against min-snap flight on a recorded trial. Needs the ``[deploy]`` extra.
"""
