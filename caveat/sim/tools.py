"""Shared plumbing of the scene command-line tools (Hydra config -> scene / environment)."""

from __future__ import annotations

from caveat.config import CONFIG_DIR, SceneToolConfig, register_configs, to_object

__all__ = ["CONFIG_DIR", "load_tool_config", "register_configs", "tool_scene"]


def load_tool_config(cfg) -> SceneToolConfig:
    """Validated dataclass of a composed ``configs/scene.yaml``."""
    return to_object(cfg)


def tool_scene(c: SceneToolConfig):
    """The scene the tool config names: family ``c.env.family`` at seed ``c.env.scene_seed`` or ``c.seed``."""
    from caveat.sim.registry import load_scene

    seed = c.seed if c.env.scene_seed is None else c.env.scene_seed
    return load_scene(c, int(seed))
