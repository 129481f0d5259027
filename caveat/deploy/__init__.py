"""Deployment (docs/deployment.md): what a lab plugs into its UAV. ``export``: the policy as ONNX graphs
for ``inference.backend=onnx``. Needs the ``[deploy]`` extra."""
