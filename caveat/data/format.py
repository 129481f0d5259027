"""The HDF5 demonstration format (robomimic-like), one file per environment family.

```
/data                      attrs: format_version, env_family, config (resolved YAML), created_by, total,
                                  env_args (JSON, robomimic's: env_name, type, env_kwargs)
/data/demo_<i>/obs/points  (T, N, 3) float32 (or float16)   OS-2 after FPS, sensor frame
/data/demo_<i>/obs/image   (T, H, W) uint8, one frame per chunk, gzip
/data/demo_<i>/obs/pose    (T, 7) float32                   odometry frame
/data/demo_<i>/actions     (T, 4) float32                   expert command issued at each step
/data/demo_<i>/coverage    (T,) float32                     % after each step (simulation-side)
/data/demo_<i>/distance    (T,) float32                     m flown after each step
/data/demo_<i>/executed    (T, 4) float32                   waypoint actually flown (differs from the
                                                            label under noise injection or DAgger)
/data/demo_<i>/source      (T,) uint8                       who flew step t: SOURCES[source[t]]
/data/demo_<i>/plans       (T, H, 4) float32, optional      the expert's H-waypoint look-ahead from the
                                                            state of step t (DAgger rounds); plans[:, 0]
                                                            equals actions
/data/demo_<i>/rewards     (T,) float32                     coverage gain of step t (percentage points;
                                                            rewards[0] includes the first scan's view,
                                                            so they sum to the episode's coverage)
/data/demo_<i>/dones       (T,) uint8                       1 at the episode's last step, else 0
/data/demo_<i>             attrs: num_samples, episode, episode_seed, scene_seed, start_pose,
                                  coverage, distance, collisions, expert, done
/mask/train, /mask/valid   (n,) bytes                       demo names of a trajectory-level split of
                                                            this file (split_indices: 2 %, seed 42)
```

Version 2 added ``rewards``, ``dones``, ``env_args`` and ``mask``, which is what robomimic's
``SequenceDataset`` and ``FileUtils`` read, so robomimic opens a caveat file as it is (docs/data.md).
Version 1 files read as before (their rewards are derived on reading where asked:
:func:`episode_rewards`); ``python -m caveat.data.export robomimic OLD NEW`` rewrites one as version 2.

``actions`` is always the label (the expert's command from the state actually reached); ``executed``
and ``source`` say what was flown. Files written before they existed read as ``executed = actions``
and ``source = 0`` (the expert, as labelled). Where ``plans`` is present, training takes the plan of
step t as its target (docs/policy.md, "DAgger"); elsewhere the target is the next H labels.

Episode ``i`` always holds the episode of index ``i`` of the collection run (its seed derives
from the run seed and ``i``), so files are comparable across runs. Writes are deterministic (no
timestamps, ``track_times=False``, fixed chunking): the same episodes give the same bytes.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from caveat.errors import DataNotFoundError, DemoFormatError

FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)  # 1: before rewards, dones, env_args and mask
# robomimic's EnvType.GYM_TYPE: env_args name a gymnasium id (caveat.sim.gym) and its keyword arguments
ROBOMIMIC_GYM_TYPE = 2
CREATED_BY = "caveat"
OBS_KEYS = ("points", "image", "pose")
# source[t]: who executed step t. expert: the expert's own command (executed == actions); perturbed: the
# expert's command moved by noise injection (DART); policy: the learner's waypoint, labelled by the
# expert (DAgger)
SOURCES = ("expert", "perturbed", "policy")


@dataclass
class Episode:
    """One demonstration in memory (arrays as in the file)."""

    points: np.ndarray  # (T, N, 3)
    image: np.ndarray  # (T, H, W) uint8
    pose: np.ndarray  # (T, 7)
    actions: np.ndarray  # (T, 4)
    coverage: np.ndarray  # (T,)
    distance: np.ndarray  # (T,)
    attrs: dict[str, Any]
    executed: np.ndarray | None = None  # (T, 4), None: the labels were flown (executed = actions)
    source: np.ndarray | None = None  # (T,) uint8 index into SOURCES, None: all "expert"
    plans: np.ndarray | None = None  # (T, H, 4): the expert's look-ahead per step, None: not recorded

    def __post_init__(self) -> None:
        if self.executed is None:
            self.executed = np.asarray(self.actions, np.float32).copy()
        if self.source is None:
            self.source = np.zeros(len(self.actions), np.uint8)

    @property
    def num_samples(self) -> int:
        return len(self.actions)

    def validate(self) -> None:
        t = len(self.actions)
        checks = [
            (self.points.ndim == 3 and self.points.shape[0] == t and self.points.shape[2] == 3, "points (T, N, 3)"),
            (self.image.ndim == 3 and self.image.shape[0] == t and self.image.dtype == np.uint8,
             "image (T, H, W) uint8"),
            (self.pose.shape == (t, 7), "pose (T, 7)"),
            (self.actions.shape == (t, 4), "actions (T, 4)"),
            (self.coverage.shape == (t,) and self.distance.shape == (t,), "coverage/distance (T,)"),
            (self.executed.shape == (t, 4), "executed (T, 4)"),
            (self.source.shape == (t,) and np.all(self.source < len(SOURCES)),
             f"source (T,) with values below {len(SOURCES)}"),
        ]
        if self.plans is not None:
            checks.append((self.plans.ndim == 3 and self.plans.shape[0] == t and self.plans.shape[2] == 4
                           and (t == 0 or np.array_equal(self.plans[:, 0], self.actions)),
                           "plans (T, H, 4) whose first waypoints are the actions"))
        for ok, what in checks:
            if not ok:
                raise DemoFormatError(f"episode {self.attrs.get('episode')}: expected {what}, got points "
                                      f"{self.points.shape}, image {self.image.shape}, pose {self.pose.shape}, "
                                      f"actions {self.actions.shape}")
        for name in ("points", "pose", "actions", "executed", "plans"):
            if getattr(self, name) is not None and not np.all(np.isfinite(getattr(self, name))):
                raise DemoFormatError(f"episode {self.attrs.get('episode')}: {name} contains NaN or inf")


def episode_rewards(coverage: np.ndarray) -> np.ndarray:
    """Each step's coverage gain in percentage points (the first step's from 0 %), so an episode's
    rewards sum to its final coverage."""
    return np.diff(np.asarray(coverage, np.float32), prepend=np.float32(0))


def split_indices(n: int, val_fraction: float = 0.02, seed: int = 42) -> tuple[list[int], list[int]]:
    """The trajectory-level train/validation split of ``n`` trajectories (the paper: 2 %, seed 42):
    ``(train, val)`` index lists, sorted. Training splits its episodes by the same rule."""
    order = np.random.default_rng(seed).permutation(n)
    n_val = 0 if val_fraction <= 0 or n < 2 else max(1, int(round(val_fraction * n)))
    return sorted(order[n_val:].tolist()), sorted(order[:n_val].tolist())


def env_args(env_name: str, family: str, **kwargs: Any) -> str:
    """``/data.attrs["env_args"]``: the JSON robomimic reads to re-create the environment
    (``gymnasium.make(env_name, family=..., **kwargs)``, see caveat.sim.gym)."""
    import json

    return json.dumps({"env_name": env_name, "type": ROBOMIMIC_GYM_TYPE,
                       "env_kwargs": {"family": family, **kwargs}}, sort_keys=True)


def _write_group(g: h5py.Group, ep: Episode, points_dtype: str = "float32") -> None:
    t = ep.num_samples
    obs = g.create_group("obs", track_order=True)
    kw = {"track_times": False}
    obs.create_dataset("points", data=ep.points.astype(points_dtype), chunks=(1, *ep.points.shape[1:]) if t else None,
                       compression="gzip", compression_opts=1, shuffle=True, **kw)
    obs.create_dataset("image", data=ep.image, chunks=(1, *ep.image.shape[1:]) if t else None,
                       compression="gzip", compression_opts=1, **kw)
    obs.create_dataset("pose", data=ep.pose.astype(np.float32), **kw)
    g.create_dataset("actions", data=ep.actions.astype(np.float32), **kw)
    g.create_dataset("coverage", data=ep.coverage.astype(np.float32), **kw)
    g.create_dataset("distance", data=ep.distance.astype(np.float32), **kw)
    g.create_dataset("executed", data=ep.executed.astype(np.float32), **kw)
    g.create_dataset("source", data=ep.source.astype(np.uint8), **kw)
    if ep.plans is not None:
        g.create_dataset("plans", data=ep.plans.astype(np.float32), **kw)
    g.create_dataset("rewards", data=episode_rewards(ep.coverage), **kw)
    g.create_dataset("dones", data=(np.arange(t) == t - 1).astype(np.uint8), **kw)
    g.attrs["num_samples"] = t
    for k, v in ep.attrs.items():
        g.attrs[k] = v


def _read_group(g: h5py.Group, where: str) -> Episode:
    try:
        obs = g["obs"]
        ep = Episode(points=obs["points"][()], image=obs["image"][()], pose=obs["pose"][()], actions=g["actions"][()],
                     coverage=g["coverage"][()], distance=g["distance"][()], attrs=dict(g.attrs),
                     executed=g["executed"][()] if "executed" in g else None,
                     source=g["source"][()] if "source" in g else None,
                     plans=g["plans"][()] if "plans" in g else None)
    except KeyError as e:
        raise DemoFormatError(f"{where}: missing dataset ({e})") from e
    except OSError as e:
        raise DemoFormatError(f"{where}: unreadable data, the file is truncated or corrupt ({e})") from e
    ep.validate()
    return ep


def write_part(path: Path, ep: Episode, points_dtype: str = "float32") -> None:
    """Write one episode to its own file, atomically (a temporary file, fsync, rename)."""
    ep.validate()
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    with h5py.File(tmp, "w", track_order=True) as f:
        _write_group(f.create_group("demo", track_order=True), ep, points_dtype)
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_part(path: Path) -> Episode:
    try:
        with h5py.File(path, "r") as f:
            return _read_group(f["demo"], str(path))
    except (OSError, KeyError) as e:
        raise DemoFormatError(f"{path}: not a readable episode part ({e})") from e


@contextmanager
def reading(where: str):
    """Turn what h5py raises on a damaged file (``OSError``, ``KeyError``, ``ValueError``, ``RuntimeError``:
    truncation, bad checksums, corrupt chunks) into a :class:`DemoFormatError` naming ``where``."""
    try:
        yield
    except DemoFormatError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError) as e:
        if not _from_h5py(e):  # caveat's own bug, not a damaged file: keep it as it is
            raise
        raise DemoFormatError(f"{where}: unreadable ({e}); the file is truncated or corrupt") from e


def _from_h5py(e: BaseException) -> bool:
    """Whether ``e`` was raised inside h5py (its innermost frame), or is an OSError (file-level)."""
    import traceback

    frames = traceback.extract_tb(e.__traceback__)
    return isinstance(e, OSError) or bool(frames and "h5py" in frames[-1].filename)


def check_file(path: str | Path) -> dict[str, Any]:
    """Open ``path`` as a caveat demo file and return its ``/data`` attributes, or raise
    :class:`DemoFormatError` saying what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError(f"no such demo file: {path}")
    if not h5py.is_hdf5(path):
        raise DemoFormatError(f"{path} is not an HDF5 file (corrupt, truncated, or another format)")
    with reading(str(path)), h5py.File(path, "r") as f:
        if "data" not in f:
            raise DemoFormatError(f"{path} is an HDF5 file but not a caveat demo file (no /data group)")
        attrs = dict(f["data"].attrs)
        if attrs.get("created_by") != CREATED_BY or "format_version" not in attrs:
            raise DemoFormatError(f"{path}: /data was not written by caveat (attrs {sorted(attrs)})")
        if int(attrs["format_version"]) not in READABLE_VERSIONS:
            raise DemoFormatError(f"{path}: format_version {attrs['format_version']}, this caveat reads "
                                  f"{', '.join(map(str, READABLE_VERSIONS))}")
        for name in f["data"]:
            if not name.startswith("demo_"):
                raise DemoFormatError(f"{path}: unexpected group /data/{name}")
        return attrs


def demo_names(path: str | Path) -> list[str]:
    with reading(str(path)), h5py.File(path, "r") as f:
        return sorted(f["data"], key=lambda n: int(n.split("_")[1]))


def read_episode(path: str | Path, name: str) -> Episode:
    with reading(f"{path}:/data/{name}"), h5py.File(path, "r") as f:
        return _read_group(f["data"][name], f"{path}:/data/{name}")


def read_episodes(path: str | Path) -> dict[int, Episode]:
    """All episodes of a demo file, keyed by episode index (validated)."""
    check_file(path)
    with reading(str(path)), h5py.File(path, "r") as f:
        return {int(n.split("_")[1]): _read_group(f["data"][n], f"{path}:/data/{n}") for n in f["data"]}


def write_file(path: str | Path, episodes: dict[int, Callable[[], Episode]], attrs: dict[str, Any],
               points_dtype: str = "float32") -> None:
    """Write a whole demo file atomically, replacing ``path``: ``episodes`` maps episode index to a
    loader, called one at a time in index order (episodes are streamed, never all in memory).
    ``attrs`` go on ``/data`` (``env_args`` among them, from :func:`env_args`; without it, exploration
    of ``env_family``); ``/mask`` holds the :func:`split_indices` split of the file's episodes."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        _write_tmp(tmp, episodes, attrs, points_dtype)
        os.replace(tmp, path)
    except BaseException:  # a failure (or Ctrl-C) midway leaves no temporary file behind
        tmp.unlink(missing_ok=True)
        raise


def _write_tmp(tmp: Path, episodes: dict[int, Callable[[], Episode]], attrs: dict[str, Any],
               points_dtype: str) -> None:
    with h5py.File(tmp, "w", track_order=True) as f:
        data = f.create_group("data", track_order=True)
        data.attrs["format_version"] = FORMAT_VERSION
        data.attrs["created_by"] = CREATED_BY
        attrs = {"env_args": env_args("caveat/Explore-v0", str(attrs.get("env_family", ""))), **attrs}
        for k, v in attrs.items():
            data.attrs[k] = v
        total = 0
        for i in sorted(episodes):
            ep = episodes[i]()
            ep.validate()
            total += ep.num_samples
            _write_group(data.create_group(f"demo_{i}", track_order=True), ep, points_dtype)
        data.attrs["total"] = total
        names = [f"demo_{i}" for i in sorted(episodes)]
        train, val = split_indices(len(names))
        mask = f.create_group("mask", track_order=True)
        for key, idx in (("train", train), ("valid", val)):
            mask.create_dataset(key, data=np.array([names[k] for k in idx], dtype="S"), track_times=False)
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
