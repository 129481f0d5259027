"""Benchmarks of the hot paths: ``python -m caveat.bench <name> [--json]`` (see docs/benchmarks.md)."""
