"""Typed configuration (Hydra structured configs): one place composes and registers them.

Each package keeps its schemas beside its code (``caveat/<package>/configuration.py``: a planner
setting lives next to the planner), and the entry points' schemas, which compose them, are in
:mod:`caveat.config.entry_points`. This package re-exports every schema (``from caveat.config import
PlannerConfig``), registers them with Hydra's ConfigStore (:func:`register_configs`), so a misspelt key
or a wrong type fails at composition time, and composes configs from code (:func:`compose`,
:func:`sim_config`, :func:`compose_entry`).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from caveat.common.parallel import RUNNERS
from caveat.config.entry_points import (
    CollectConfig,
    DaggerConfig,
    DemoConfig,
    EvalConfig,
    Ros2NodeConfig,
    SceneToolConfig,
    SimBridgeConfig,
    SimConfig,
    TrainRunConfig,
)
from caveat.deploy.configuration import (
    DdsConfig,
    Ros2TopicsConfig,
)
from caveat.errors import ConfigError
from caveat.eval.configuration import (
    AblationConfig,
)
from caveat.expert.configuration import (
    DatasetConfig,
    ExpertConfig,
    LearnerConfig,
)
from caveat.inference.configuration import (
    GuidanceConfig,
    PlannerConfig,
    RollingConfig,
)
from caveat.models.configuration import (
    BETA_SCHEDULES,
    ModelConfig,
)
from caveat.sim.configuration import (
    CameraConfig,
    CoverageConfig,
    EnvConfig,
    FlightConfig,
    ForwardLidarConfig,
    MeshEnvConfig,
    Os2Config,
    SensorsConfig,
    ServoingConfig,
)
from caveat.train.configuration import (
    AUG_OPS,
    AugmentConfig,
    AugOp,
    TrainConfig,
)

# every schema, from the package that keeps it (and the runner kinds, from caveat.common.parallel)
__all__ = [
    "AUG_OPS", "AblationConfig", "AugOp", "AugmentConfig", "BETA_SCHEDULES", "CameraConfig", "CollectConfig",
    "CoverageConfig", "DaggerConfig", "DatasetConfig", "DdsConfig", "DemoConfig", "EnvConfig", "EvalConfig",
    "ExpertConfig", "FlightConfig", "ForwardLidarConfig", "GuidanceConfig", "LearnerConfig", "MeshEnvConfig",
    "ModelConfig", "Os2Config", "PlannerConfig", "RUNNERS", "RollingConfig", "Ros2NodeConfig",
    "Ros2TopicsConfig", "SceneToolConfig", "SensorsConfig", "ServoingConfig", "SimBridgeConfig", "SimConfig",
    "TrainConfig", "TrainRunConfig",
]

CONFIG_DIR = str(Path(__file__).resolve().parents[2] / "configs")


def register_configs() -> None:
    """Register the schemas with Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name="scene_tool_schema", node=SceneToolConfig)
    cs.store(name="collect_schema", node=CollectConfig)
    cs.store(name="demo_schema", node=DemoConfig)
    cs.store(name="dagger_schema", node=DaggerConfig)
    cs.store(name="train_schema", node=TrainRunConfig)
    cs.store(name="eval_schema", node=EvalConfig)
    cs.store(name="ros2_schema", node=Ros2NodeConfig)
    cs.store(name="sim_bridge_schema", node=SimBridgeConfig)
    cs.store(group="ablation", name="ablation_schema", node=AblationConfig)
    cs.store(group="model", name="model_schema", node=ModelConfig)
    cs.store(group="train", name="train_schema", node=TrainConfig)
    cs.store(group="expert", name="expert_schema", node=ExpertConfig)
    cs.store(group="dataset", name="dataset_schema", node=DatasetConfig)
    cs.store(group="env", name="env_schema", node=EnvConfig)
    cs.store(group="sensors", name="sensors_schema", node=SensorsConfig)
    cs.store(group="flight", name="flight_schema", node=FlightConfig)
    cs.store(group="coverage", name="coverage_schema", node=CoverageConfig)


def nonfinite_keys(node: Any, path: str = "") -> list[str]:
    """Dotted keys of every NaN or infinite number in a config (a DictConfig, dict, list or dataclass)."""
    if OmegaConf.is_config(node) or hasattr(node, "__dataclass_fields__"):
        node = OmegaConf.to_container(OmegaConf.structured(node) if not OmegaConf.is_config(node) else node,
                                      resolve=True, throw_on_missing=False)
    if isinstance(node, float):
        return [] if math.isfinite(node) else [path or "<value>"]
    if isinstance(node, dict):
        return [k for key, v in node.items() for k in nonfinite_keys(v, f"{path}.{key}" if path else str(key))]
    if isinstance(node, list | tuple):
        return [k for i, v in enumerate(node) for k in nonfinite_keys(v, f"{path}[{i}]")]
    return []


def check_finite(cfg: Any) -> None:
    """Every number of a configuration must be finite: a NaN or inf size, limit or rate would pass the
    range checks (``inf > 0``) and fail far away, in numerical code."""
    bad = nonfinite_keys(cfg)
    if bad:
        raise ConfigError(f"{', '.join(bad)}: must be a finite number (got NaN or inf)")


def to_object(cfg: Any) -> Any:
    """A DictConfig backed by a schema -> the dataclass instance (checks every number is finite, then
    runs every ``__post_init__``)."""
    check_finite(cfg)
    return OmegaConf.to_object(cfg)


@functools.cache
def _schema_node(schema: type) -> Any:
    """``OmegaConf.structured(schema)``, built once per schema: building it walks every nested dataclass,
    several times the cost of the deep copy that ``OmegaConf.merge`` makes of its first argument. Only
    :func:`compose` sees it, and merge never changes it (tests/reliability/test_bad_inputs.py)."""
    return OmegaConf.structured(schema)


def compose(schema: type, *overrides: Any) -> Any:
    """The dataclass ``schema`` with nested-dict or DictConfig ``overrides`` merged in, validated. A wrong
    type or an unknown key is a :class:`ConfigError` naming the key."""
    from omegaconf.errors import OmegaConfBaseException

    try:
        merged = OmegaConf.merge(_schema_node(schema), *(OmegaConf.create(o) if isinstance(o, dict) else o
                                                         for o in overrides))
    except OmegaConfBaseException as e:
        where = getattr(e, "full_key", None) or ", ".join(k for o in overrides for k in _dotted(o))
        raise ConfigError(f"{str(e).splitlines()[0]} (key {where})") from e
    return to_object(merged)


def _dotted(node: Any, prefix: str = "") -> list[str]:
    if OmegaConf.is_config(node):
        node = OmegaConf.to_container(node)
    if not isinstance(node, dict) or not node:
        return [prefix] if prefix else []
    return [k for key, v in node.items() for k in _dotted(v, f"{prefix}.{key}" if prefix else str(key))]


def sim_config(**overrides: Any) -> SimConfig:
    """A :class:`SimConfig` from nested keyword overrides, e.g. ``sim_config(env={"family": "two_rooms"})``."""
    return compose(SimConfig, overrides)


def compose_entry(name: str, overrides: list[str]):
    """Entry point ``name``'s config (``configs/<name>.yaml``) with command-line style overrides, inside or
    outside a running Hydra app (the demo and DAgger run collection, training and evaluation this way)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_configs()
    if GlobalHydra.instance().is_initialized():
        return hydra_compose(config_name=name, overrides=overrides)
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return hydra_compose(config_name=name, overrides=overrides)
