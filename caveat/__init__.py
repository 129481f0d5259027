"""caveat: recurrent multimodal diffusion planning for mapless aerial exploration.

The package follows the data flow of ``docs/architecture.md``:
``sim`` -> ``expert`` -> ``data`` -> ``train`` -> ``models`` -> ``inference`` -> ``eval``,
with ``geometry`` holding the spatial kernels shared by ``sim``, ``expert`` and ``inference``.
Importing ``caveat`` creates no GL context and downloads nothing. It registers two gymnasium
environment ids, ``caveat/Explore-v0`` and ``caveat/Servo-v0`` (``caveat.sim.gym``: ids only, nothing
is built until ``gymnasium.make``). Its one environment default: without a display, ``MUJOCO_GL``
is set to ``egl`` when unset, so that MuJoCo (imported later) renders headless with software GL.
It must precede ``import mujoco``; code that imports MuJoCo first should set ``MUJOCO_GL=egl``
itself.

``caveat.load_policy(source)`` loads a policy from a shipped name (``caveat-small``), a policy folder, a
training run or a checkpoint file (:mod:`caveat.train.sources`); it is imported on first use, so
``import caveat`` stays light.
"""

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"
__all__ = ["load_policy"]


def __getattr__(name: str):
    if name == "load_policy":  # torch and the model code load on first use, not with the package
        from caveat.train.sources import load_policy

        return load_policy
    raise AttributeError(f"module 'caveat' has no attribute {name!r}")


def _register_gym_ids() -> None:
    try:
        from caveat.sim.gym import register
    except ImportError:  # pragma: no cover - gymnasium is a dependency; a broken install still imports caveat
        return
    register()


_register_gym_ids()
