"""Demonstrations for other tools: robomimic and LeRobot (docs/data.md).

```bash
python -m caveat.data.export robomimic data/demos/two_rooms.h5 two_rooms_v2.h5   # any caveat file -> format 2
python -m caveat.data.export robomimic --normalize-actions data/demos/two_rooms.h5 two_rooms_norm.h5
python -m caveat.data.export lerobot data/demos/small lerobot/caveat_small        # files or folders -> LeRobot v3.0
```

**robomimic.** A caveat demo file of format version 2 is a robomimic dataset as it stands
(``/data/demo_i/{obs,actions,rewards,dones}``, ``num_samples``, ``/data.attrs["env_args"]``,
``/mask/train`` and ``/mask/valid``): robomimic's ``SequenceDataset`` opens it. ``robomimic`` here
rewrites a file of any readable version as version 2, so files written before version 2 gain those
fields; it writes a new file (an existing output or a folder is refused, never replaced).
``--normalize-actions`` maps each action dimension to [-1, 1] (robomimic's ``get_dataset_info`` and
policies expect it), the bounds in ``/data.attrs["action_low"]`` / ``["action_high"]``;
``denormalize_actions(a, *action_bounds(path))`` undoes it.

**LeRobot.** The ``lerobot`` package pins torch below the version caveat uses, so it does not go
beside it (docs/data.md: a virtual environment of its own, and ``scripts/check_lerobot_export.py``
that loads an export with it); this writer produces the LeRobot dataset format v3.0 with pyarrow (the
``[export]`` extra), typed as LeRobot's own writer (Hugging Face ``datasets``) types it:

```
meta/info.json                               codebase_version v3.0, fps, features, totals, paths
meta/stats.json                              min, max, mean, std, count per feature
meta/tasks.parquet                           index ``task`` (the string), column task_index
meta/episodes/chunk-000/file-000.parquet     one row per episode: its length, tasks, rows in the data files
data/chunk-000/file-XXX.parquet              one row per frame, episodes kept whole within a file
```

Features (one frame per decision step, ``fps`` = 1 / ``flight.decision_dt``):
``observation.images.camera`` (the grey camera as PNG, ``image``, [H, W, 1]), ``observation.points``
([N, 3], sensor frame), ``observation.state`` (the odometry pose [x, y, z, qw, qx, qy, qz]), ``action``
(the expert's waypoint label [x, y, z, yaw]), ``action.executed`` (what was flown), ``source``
(0 expert, 1 perturbed, 2 policy), ``next.reward`` (coverage gain, percentage points), ``next.done``,
``action.plan`` ([H, 4], where every episode has the expert's look-ahead), and LeRobot's own
``timestamp``, ``frame_index``, ``episode_index``, ``index`` and ``task_index``. The task of an
episode is its family (``explore two_rooms``). Image statistics are over pixels scaled to [0, 1];
array statistics reduce every axis but the last.
"""

from __future__ import annotations

import argparse
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import OmegaConf

from caveat.data.dataset import find_demo_files
from caveat.data.format import (
    SOURCES,
    Episode,
    check_file,
    demo_names,
    env_args,
    episode_rewards,
    read_episode,
    write_file,
)
from caveat.errors import ConfigError, OutputError, user_errors

LEROBOT_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # files per chunk folder (LeRobot's default)
DATA_FILE_MB = 100  # a data file is closed once it holds about this much (LeRobot's default)
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"


# -- robomimic --------------------------------------------------------------------------------------
ACTION_LOW, ACTION_HIGH = "action_low", "action_high"  # /data attrs of a normalised-action export


def action_bounds(path: str | Path) -> tuple[np.ndarray, np.ndarray] | None:
    """The per-dimension bounds ``(low, high)`` a ``--normalize-actions`` export stored in
    ``/data.attrs["action_low"]`` and ``["action_high"]``; None for a file whose actions are in metres."""
    import h5py

    with h5py.File(path, "r") as f:
        a = f["data"].attrs
        if ACTION_LOW not in a:
            return None
        return np.asarray(a[ACTION_LOW], np.float64), np.asarray(a[ACTION_HIGH], np.float64)


def normalize_actions(actions: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Map each action dimension from [low, high] to [-1, 1] (a dimension with low == high maps to -1;
    values outside [low, high] are clipped)."""
    low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
    span = np.where(high > low, high - low, 1.0)
    return np.clip(2.0 * (np.asarray(actions, np.float64) - low) / span - 1.0, -1.0, 1.0).astype(np.float32)


def denormalize_actions(actions: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Undo ``normalize_actions``: map [-1, 1] back to [low, high] per dimension (metres and radians,
    the odometry-frame waypoint x, y, z, yaw). A policy trained on a normalised export predicts in
    [-1, 1]; pass its output through this with ``action_bounds(export)`` before flying it."""
    low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
    return low + (np.asarray(actions, np.float64) + 1.0) * 0.5 * (high - low)


def to_robomimic(src: str | Path, out: str | Path, normalize: bool = False) -> Path:
    """Rewrite the caveat demo file ``src`` (any readable version) as format version 2 at ``out``.

    ``normalize``: map every action dimension to [-1, 1] (robomimic's ``get_dataset_info`` and its
    algorithms expect that range), the per-dimension bounds over the whole file stored in
    ``/data.attrs["action_low"]`` and ``["action_high"]`` (``denormalize_actions`` undoes it). Only
    ``actions`` is normalised: ``executed`` and ``plans`` stay in metres."""
    src, out = Path(src), Path(out)
    attrs = check_file(src)
    if out.resolve() == src.resolve():
        raise ConfigError(f"{out}: the output would replace its source; choose another path")
    if out.is_dir():
        raise ConfigError(f"{out} is a folder; the robomimic export writes one file: name it (e.g. {out / src.name})")
    if out.exists():
        raise ConfigError(f"{out} exists; the robomimic export writes a new file and never replaces one "
                          "(choose another path, or remove it)")
    if normalize and ACTION_LOW in attrs:
        raise ConfigError(f"{src}: its actions are already normalised (it has /data.attrs[{ACTION_LOW!r}]); "
                          "export it without --normalize-actions")
    keep = {k: v for k, v in attrs.items() if k not in ("format_version", "created_by", "total")}
    if "env_args" not in keep:
        cfg = OmegaConf.to_container(OmegaConf.create(str(attrs.get("config") or "{}")))
        name = "caveat/Servo-v0" if isinstance(cfg, dict) and cfg.get("task") == "servoing" else "caveat/Explore-v0"
        keep["env_args"] = env_args(name, str(attrs.get("env_family", "")))
    names = demo_names(src)
    import h5py

    with h5py.File(src, "r") as f:  # keep float16 points as float16
        dtype = str(f[f"data/{names[0]}/obs/points"].dtype) if names else "float32"
        if normalize:  # bounds over every demo of the file, per dimension
            acts = [np.asarray(f[f"data/{n}/actions"][()], np.float64) for n in names]
            acts = [a for a in acts if len(a)]
            if not acts:
                raise ConfigError(f"{src}: no actions to normalise")
            low, high = np.min([a.min(0) for a in acts], 0), np.max([a.max(0) for a in acts], 0)
            keep[ACTION_LOW], keep[ACTION_HIGH] = low, high

    def load(n: str) -> Episode:
        ep = read_episode(src, n)
        if normalize:  # executed was filled from the metre labels when read: it stays in metres
            ep.actions = normalize_actions(ep.actions, keep[ACTION_LOW], keep[ACTION_HIGH])
        return ep

    loaders = {int(n.split("_")[1]): (lambda n=n: load(n)) for n in names}
    try:
        write_file(out, loaders, keep, points_dtype="float16" if dtype == "float16" else "float32")
    except OSError as e:  # an unwritable place (a damaged source is a DemoFormatError, not an OSError)
        raise OutputError(f"cannot write {out} ({e.strerror or type(e).__name__}): nothing was written there") from e
    return out


# -- LeRobot ----------------------------------------------------------------------------------------
def _png(image: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    return buf.getvalue()


def _features(ep: Episode, with_plans: bool) -> dict[str, dict[str, Any]]:
    h, w = ep.image.shape[1:]
    f = {
        "observation.images.camera": {"dtype": "image", "shape": [h, w, 1], "names": ["height", "width", "channels"]},
        "observation.points": {"dtype": "float32", "shape": list(ep.points.shape[1:]), "names": ["point", "xyz"]},
        "observation.state": {"dtype": "float32", "shape": [7], "names": ["x", "y", "z", "qw", "qx", "qy", "qz"]},
        "action": {"dtype": "float32", "shape": [4], "names": ["x", "y", "z", "yaw"]},
        "action.executed": {"dtype": "float32", "shape": [4], "names": ["x", "y", "z", "yaw"]},
        "source": {"dtype": "int64", "shape": [1], "names": None},
        "next.reward": {"dtype": "float32", "shape": [1], "names": None},
        "next.done": {"dtype": "bool", "shape": [1], "names": None},
    }
    if with_plans:
        f["action.plan"] = {"dtype": "float32", "shape": list(ep.plans.shape[1:]), "names": ["waypoint", "xyzyaw"]}
    f["timestamp"] = {"dtype": "float32", "shape": [1], "names": None}
    for k in ("frame_index", "episode_index", "index", "task_index"):
        f[k] = {"dtype": "int64", "shape": [1], "names": None}
    return f


def _columns(ep: Episode, ep_index: int, first: int, task_index: int, fps: float, with_plans: bool) -> dict:
    t = ep.num_samples
    done = np.zeros(t, bool)
    done[-1:] = True
    cols = {
        "observation.images.camera": [{"bytes": _png(im), "path": None} for im in ep.image],
        "observation.points": ep.points.astype(np.float32),
        "observation.state": ep.pose.astype(np.float32),
        "action": ep.actions.astype(np.float32),
        "action.executed": ep.executed.astype(np.float32),
        "source": ep.source.astype(np.int64),
        "next.reward": episode_rewards(ep.coverage),
        "next.done": done,
    }
    if with_plans:
        cols["action.plan"] = ep.plans.astype(np.float32)
    cols.update(timestamp=(np.arange(t) / fps).astype(np.float32), frame_index=np.arange(t, dtype=np.int64),
                episode_index=np.full(t, ep_index, np.int64), index=np.arange(first, first + t, dtype=np.int64),
                task_index=np.full(t, task_index, np.int64))
    return cols


ARRAY_ND = {2: "Array2D", 3: "Array3D", 4: "Array4D", 5: "Array5D"}  # Hugging Face datasets' names


def _hf_feature(feature: dict) -> dict:
    """The Hugging Face ``datasets`` feature LeRobot 0.4.4 makes of one of its features
    (``lerobot.datasets.utils.get_hf_features_from_features``), as ``Features.to_dict()`` writes it."""
    shape = list(feature["shape"])
    if feature["dtype"] == "image":
        return {"_type": "Image"}
    if shape == [1]:
        return {"dtype": feature["dtype"], "_type": "Value"}
    if len(shape) == 1:
        return {"feature": {"dtype": feature["dtype"], "_type": "Value"}, "length": shape[0], "_type": "List"}
    return {"shape": shape, "dtype": feature["dtype"], "_type": ARRAY_ND[len(shape)]}


def _field(name: str, feature: dict, arr):
    """The parquet field of one column; an N-D feature carries the extension name and metadata of
    ``datasets``' ArrayND type (what a table written by LeRobot holds), so ``datasets`` reads it back as one."""
    import pyarrow as pa

    hf = _hf_feature(feature)
    meta = None
    if hf["_type"] in ARRAY_ND.values():
        meta = {"ARROW:extension:name": f"datasets.features.features.{hf['_type']}ExtensionType",
                "ARROW:extension:metadata": json.dumps([hf["shape"], hf["dtype"]])}
    return pa.field(name, arr.type, metadata=meta)


def _arrow(values, feature: dict):
    """A pyarrow array of one column, typed as LeRobot's writer (Hugging Face ``datasets``) types it:
    a struct for images, a scalar for shape [1], a fixed-size list for a vector, and nested
    (variable-size) lists for an N-D feature, ``datasets``' ArrayND storage."""
    import pyarrow as pa

    if feature["dtype"] == "image":
        return pa.array(values, type=pa.struct([("bytes", pa.binary()), ("path", pa.string())]))
    arr = np.asarray(values)
    if arr.ndim == 1:
        return pa.array(arr)
    if arr.ndim == 2:
        return pa.FixedSizeListArray.from_arrays(pa.array(arr.reshape(-1)), int(arr.shape[1]))
    flat = pa.array(arr.reshape(-1))
    count = arr.size
    for n in reversed(arr.shape[1:]):
        count //= int(n)
        flat = pa.ListArray.from_arrays(pa.array(np.arange(count + 1, dtype=np.int32) * int(n)), flat)
    return flat


class _Stats:
    """Running min, max, sum and sum of squares of one feature, over every axis but the last."""

    def __init__(self) -> None:
        self.n, self.lo, self.hi, self.s, self.s2 = 0, None, None, 0.0, 0.0

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64).reshape(-1, x.shape[-1] if x.ndim > 1 else 1)
        self.n += len(x)
        self.s = self.s + x.sum(0)
        self.s2 = self.s2 + (x * x).sum(0)
        self.lo = x.min(0) if self.lo is None else np.minimum(self.lo, x.min(0))
        self.hi = x.max(0) if self.hi is None else np.maximum(self.hi, x.max(0))

    def result(self, image: bool = False) -> dict[str, list]:
        mean = self.s / self.n
        std = np.sqrt(np.maximum(self.s2 / self.n - mean * mean, 0.0))
        shape = (-1, 1, 1) if image else (-1,)  # LeRobot keeps image statistics as (C, 1, 1)
        return {"min": self.lo.reshape(shape).tolist(), "max": self.hi.reshape(shape).tolist(),
                "mean": mean.reshape(shape).tolist(), "std": std.reshape(shape).tolist(), "count": [self.n]}


def to_lerobot(sources: list[str], out: str | Path, fps: float | None = None, file_mb: float = DATA_FILE_MB) -> Path:
    """Write every episode of the demo files (or folders) ``sources`` as one LeRobot v3.0 dataset in
    ``out`` (which must not exist or be empty). ``fps``: frames per second (default: 1 / the first
    file's ``flight.decision_dt``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = find_demo_files(sources)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out} exists and is a file; a LeRobot export writes a new folder")
    if out.exists() and any(out.iterdir()):
        raise ConfigError(f"{out} exists and is not empty; a LeRobot export writes a new folder")
    refs = [(f, n) for f in files for n in demo_names(f)]
    if not refs:
        raise ConfigError(f"no episodes in {', '.join(files)}")
    family_of = {f: str(check_file(f).get("env_family", "unknown")) for f in files}
    families = list(dict.fromkeys(family_of.values()))  # one task per family, in file order
    if fps is None:
        cfg = OmegaConf.to_container(OmegaConf.create(str(check_file(files[0]).get("config") or "{}")))
        fps = 1.0 / float(((cfg or {}).get("flight") or {}).get("decision_dt", 1.0))
    first = read_episode(*refs[0])
    with_plans = all(read_episode(f, n).plans is not None for f, n in refs) if first.plans is not None else False
    features = _features(first, with_plans)
    stats = {k: _Stats() for k, v in features.items() if v["dtype"] != "image"}
    stats["observation.images.camera"] = _Stats()
    fields = list(features.items())
    hf_meta = json.dumps({"info": {"features": {k: _hf_feature(v) for k, v in fields}}})

    episodes, batch, batch_bytes, file_index, index = [], [], 0, 0, 0

    def flush() -> None:
        nonlocal batch, batch_bytes, file_index
        if not batch:
            return
        cols = {k: pa.concat_arrays([b[k] for b in batch]) for k, _ in fields}
        schema = pa.schema([_field(k, v, cols[k]) for k, v in fields], metadata={"huggingface": hf_meta})
        table = pa.Table.from_arrays([cols[k] for k, _ in fields], schema=schema)
        path = out / DATA_PATH.format(chunk_index=file_index // CHUNKS_SIZE, file_index=file_index % CHUNKS_SIZE)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, path)
        batch, batch_bytes, file_index = [], 0, file_index + 1

    for e, (f, n) in enumerate(refs):
        ep = read_episode(f, n)
        if ep.image.shape[1:] != first.image.shape[1:] or ep.points.shape[1:] != first.points.shape[1:]:
            raise ConfigError(f"{f}:{n}: image {ep.image.shape[1:]} / points {ep.points.shape[1:]} differ from the "
                              f"first episode's {first.image.shape[1:]} / {first.points.shape[1:]}: one LeRobot "
                              "dataset holds one shape per feature")
        task = families.index(family_of[f])
        cols = _columns(ep, e, index, task, fps, with_plans)
        for k, s in stats.items():
            s.add(ep.image[..., None] / 255.0 if k == "observation.images.camera" else np.asarray(cols[k], float))
        arrays = {k: _arrow(cols[k], v) for k, v in fields}
        episodes.append({"episode_index": e, "tasks": [f"explore {families[task]}"], "length": ep.num_samples,
                         "data/chunk_index": file_index // CHUNKS_SIZE, "data/file_index": file_index % CHUNKS_SIZE,
                         "dataset_from_index": index, "dataset_to_index": index + ep.num_samples,
                         "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                         "source_file": str(Path(f).resolve()), "source_demo": n})
        batch.append(arrays)
        batch_bytes += sum(a.nbytes for a in arrays.values())
        index += ep.num_samples
        if batch_bytes >= file_mb * 1e6:
            flush()
    flush()

    meta = out / "meta"
    (meta / "episodes" / "chunk-000").mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(episodes), out / EPISODES_PATH)
    import pandas as pd

    tasks = pd.DataFrame({"task_index": np.arange(len(families), dtype=np.int64)},
                         index=pd.Index([f"explore {f}" for f in families], name="task"))
    tasks.to_parquet(meta / "tasks.parquet")
    (meta / "stats.json").write_text(json.dumps(
        {k: s.result(image=features[k]["dtype"] == "image") for k, s in stats.items()}, indent=1))
    info = {"codebase_version": LEROBOT_VERSION, "robot_type": "caveat_uav", "total_episodes": len(episodes),
            "total_frames": index, "total_tasks": len(families), "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": file_mb, "video_files_size_in_mb": 200, "fps": fps,
            "splits": {"train": f"0:{len(episodes)}"}, "data_path": DATA_PATH, "video_path": None,
            "features": features,
            "caveat": {"sources": [str(Path(f).resolve()) for f in files], "sources_legend": list(SOURCES)}}
    (meta / "info.json").write_text(json.dumps(info, indent=1))
    return out


@user_errors
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m caveat.data.export", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="kind", required=True)
    r = sub.add_parser("robomimic", help="rewrite a demo file as format version 2 (robomimic reads it)")
    r.add_argument("src")
    r.add_argument("out")
    r.add_argument("--normalize-actions", action="store_true",
                   help="map each action dimension to [-1, 1] (robomimic expects it); the bounds go to "
                        "/data.attrs action_low / action_high (caveat.data.export.denormalize_actions undoes it)")
    lr = sub.add_parser("lerobot", help="demo files or folders -> one LeRobot v3.0 dataset folder")
    lr.add_argument("sources", nargs="+", help="demo files or folders, then the output folder last")
    lr.add_argument("--fps", type=float, default=None)
    a = p.parse_args(argv)
    if a.kind == "robomimic":
        print(f"wrote {to_robomimic(a.src, a.out, normalize=a.normalize_actions)}")
    else:
        if len(a.sources) < 2:
            p.error("lerobot needs at least one source and the output folder")
        try:
            import pandas  # noqa: F401
            import pyarrow  # noqa: F401
        except ImportError as e:
            raise ConfigError(f"the LeRobot export needs pyarrow and pandas: pip install -e .[export] ({e})") from e
        out = to_lerobot(a.sources[:-1], a.sources[-1], a.fps)
        info = json.loads((out / "meta" / "info.json").read_text())
        print(f"wrote {out}: {info['total_episodes']} episodes, {info['total_frames']} frames ({LEROBOT_VERSION})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
