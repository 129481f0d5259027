"""Deployment (docs/deployment.md): what a lab plugs into its UAV. ``ros2``: the planner as a ROS 2 node
over DDS and the simulator bridge; ``export``: the policy as ONNX graphs for ``inference.backend=onnx``;
``trajectory``: the tracker against min-snap flight on a recorded trial. Needs the ``[deploy]`` extra.
"""

from caveat.errors import ConfigError


def require_extra(*modules: str) -> None:
    """A clear error naming the ``[deploy]`` extra when one of ``modules`` is not installed."""
    import importlib.util

    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise ConfigError(f"{', '.join(missing)} not installed: ROS 2 interop and ONNX need the [deploy] extra "
                          "(pip install -e .[deploy])")
