"""Training windows over demo files (paper Sec. II-C).

A *window* ends at step t of an episode: the observations t - 32 .. t (W = 33; steps before the
episode start are padding) and the expert commands t .. t + 7 (H = 8). Only windows whose eight
commands all lie inside the episode are used (the paper's sampler "cannot create a full action
sequence" past the end and stops), so an episode of T steps gives T - H + 1 windows.

An episode that records ``plans`` (a DAgger round: the expert's H-waypoint look-ahead from each state
the learner reached) is labelled by them instead: the target of the window ending at t is plans[t],
and every step has one, so it gives T windows. The next recorded commands of such an episode trace
the path the learner flew, not the expert's (docs/policy.md, "DAgger").

Windows are served in *segments* of K consecutive windows of one episode: the W - 1 + K
observations they need and their K plans, so that the policy encodes each observation once
(:mod:`caveat.models.policy`). K = 1 gives the naive per-window batches. With ``trail`` M > 0 each
item also holds every window's trail (:mod:`caveat.geometry.trail`): ``trail`` (K, M, 4), ``trail_valid``
(K, M).

The split is by trajectory: all episodes of all files are shuffled with ``split_seed`` (42) and a
fraction ``val_fraction`` (2 %, at least one when there are two or more) is held out. HDF5 files
are opened lazily in each data-loading process.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from caveat.data.format import DemoFormatError, check_file, reading, split_indices
from caveat.errors import DataNotFoundError
from caveat.geometry.trail import TRAIL_FEATURES, trail_at


@dataclass(frozen=True)
class EpisodeRef:
    file: str
    name: str  # demo_<i>
    length: int  # T
    plan_horizon: int = 0  # H of its recorded ``plans`` (the targets), 0: targets are the next H actions


def _is_collection_scratch(f: Path, root: Path) -> bool:
    """Files a collection in progress owns below ``root``: its per-episode parts (``<out>.parts/``), the
    temporary file of an atomic write, and the lock file. Training never reads them."""
    inner = f.relative_to(root).parts[:-1]
    return any(part.endswith(".parts") for part in inner) or f.name.endswith((".tmp", ".lock"))


def find_demo_files(paths: list[str]) -> list[str]:
    """Demo files named directly or found (recursively, *.h5 / *.hdf5) in folders; sorted. The parts of
    an interrupted collection (``<out>.parts/episode_*.h5``) are skipped: rerunning the collection
    assembles them into ``<out>``."""
    out: list[str] = []
    scratch: list[Path] = []
    for p in paths:
        q = Path(p)
        if q.is_dir():
            found = sorted(q.rglob("*.h5")) + sorted(q.rglob("*.hdf5"))
            out += [str(f) for f in found if not _is_collection_scratch(f, q)]
            scratch += [f.parent for f in found if _is_collection_scratch(f, q)]
        elif q.is_file():
            out.append(str(q))
        else:
            raise DataNotFoundError(f"no demo file or folder at {p}")
    if not out:
        hint = "; collect some with python -m caveat.expert.collect"
        if scratch:
            folders = ", ".join(sorted({str(f) for f in scratch}))
            hint = (f"; {folders} holds the episodes of an interrupted collection: rerun the same collect "
                    "command to finish its file")
        raise DataNotFoundError(f"no demo files (*.h5) in {paths}{hint}")
    return sorted(dict.fromkeys(out))


def list_episodes(files: list[str], end_at_coverage: float | None = None) -> list[EpisodeRef]:
    """Every episode of ``files``, in file order and then by index. With ``end_at_coverage`` (%), an
    episode ends at its first step whose recorded ``coverage`` (after the step) reached it: the
    episode as a collection that stopped there would have recorded it."""
    eps = []
    for f in files:
        check_file(f)
        with reading(f), h5py.File(f, "r") as h:
            for name in sorted(h["data"], key=lambda n: int(n.split("_")[1])):
                g = h["data"][name]
                for key in ("obs/points", "obs/image", "obs/pose", "actions"):
                    if key not in g:
                        raise DemoFormatError(f"{f}:/data/{name} has no {key}: not the caveat demo layout")
                t = int(g["actions"].shape[0])
                if g["obs/points"].shape[0] != t or g["obs/image"].shape[0] != t or g["obs/pose"].shape != (t, 7):
                    raise DemoFormatError(f"{f}:/data/{name}: observation and action lengths differ")
                ph = 0
                if "plans" in g:
                    shape = g["plans"].shape
                    if len(shape) != 3 or shape[0] != t or shape[2] != 4:
                        raise DemoFormatError(f"{f}:/data/{name}: plans has shape {shape}, expected ({t}, H, 4)")
                    ph = int(shape[1])
                if end_at_coverage is not None:
                    t = _ended_at(g, f, name, t, end_at_coverage)
                eps.append(EpisodeRef(f, name, t, ph))
    return eps


def _ended_at(g: h5py.Group, f: str, name: str, t: int, pct: float) -> int:
    """The length of episode ``g`` (``t`` steps recorded) ended at its first step with coverage >= ``pct``."""
    if "coverage" not in g:
        raise DemoFormatError(f"{f}:/data/{name} records no coverage: train.end_at_coverage cannot end it")
    cov = np.asarray(g["coverage"][:], dtype=float)
    if cov.shape != (t,):
        raise DemoFormatError(f"{f}:/data/{name}: coverage has shape {cov.shape}, expected ({t},)")
    if not np.all(np.isfinite(cov)):
        raise DemoFormatError(f"{f}:/data/{name}: coverage contains NaN or inf (a corrupt file)")
    hit = np.flatnonzero(cov >= pct)
    return int(hit[0]) + 1 if len(hit) else t


def data_fingerprint(eps: list[EpisodeRef]) -> dict[str, dict]:
    """What a training run saw of each demo file: episode count, total steps, and a digest of every
    episode's name, length and seeds (``episode_seed``, ``scene_seed`` where recorded). A resumed run
    compares it with the files' present content (the same paths may hold other episodes)."""
    out: dict[str, dict] = {}
    for f in dict.fromkeys(ep.file for ep in eps):
        mine = [e for e in eps if e.file == f]
        h = hashlib.sha256()
        with reading(f), h5py.File(f, "r") as hf:
            h.update(str(hf["data"].attrs.get("config", "")).encode())
            for e in mine:
                a = hf["data"][e.name].attrs
                h.update(f"{e.name}:{e.length}:{a.get('episode_seed', '')}:{a.get('scene_seed', '')};".encode())
        out[f] = {"episodes": len(mine), "steps": int(sum(e.length for e in mine)), "digest": h.hexdigest()[:16]}
    return out


def fingerprint_changes(saved: dict[str, dict], now: dict[str, dict]) -> list[str]:
    """Human-readable differences between two :func:`data_fingerprint` results (empty: same data)."""
    diffs = []
    for f in sorted(set(saved) | set(now)):
        a, b = saved.get(f), now.get(f)
        if a is None or b is None:
            continue  # a file added or removed: the file lists differ, reported by the caller
        if (a["episodes"], a["steps"]) != (b["episodes"], b["steps"]):
            diffs.append(f"{f}: {a['episodes']} episodes / {a['steps']} steps when the run started, now "
                         f"{b['episodes']} / {b['steps']}")
        elif a["digest"] != b["digest"]:
            diffs.append(f"{f}: same size ({a['episodes']} episodes / {a['steps']} steps) but other episodes "
                         "(lengths, seeds or collection config differ)")
    return diffs


def observation_shapes(eps: list[EpisodeRef]) -> dict[str, list[int]]:
    """The per-step observation shapes of a set of episodes (``points``: [N, 3], ``image``: [H, W]);
    all episodes must agree, since the policy is trained for (and deployed with) one sensor setup."""
    seen: dict[tuple, str] = {}
    for f in dict.fromkeys(ep.file for ep in eps):
        with reading(f), h5py.File(f, "r") as h:
            for ep in (e for e in eps if e.file == f):
                g = h["data"][ep.name]["obs"]
                seen.setdefault((tuple(g["points"].shape[1:]), tuple(g["image"].shape[1:])), f"{f}:{ep.name}")
    if len(seen) > 1:
        detail = "; ".join(f"{where}: points {p}, image {i}" for (p, i), where in seen.items())
        raise DemoFormatError(f"demo episodes disagree on observation shapes ({detail})")
    (points, image), = seen
    return {"points_shape": list(points), "image_shape": list(image)}


def split_episodes(eps: list[EpisodeRef], val_fraction: float, seed: int) -> tuple[list[EpisodeRef], list[EpisodeRef]]:
    """Trajectory-level split with a fixed seed (the paper: 2 % validation, seed 42): the rule of
    :func:`caveat.data.format.split_indices`, which also writes each file's ``/mask``."""
    train, val = split_indices(len(eps), val_fraction, seed)
    return [eps[i] for i in train], [eps[i] for i in val]


class SegmentDataset(Dataset):
    """Item ``i``: a segment of K windows (see the module docstring) as numpy arrays."""

    def __init__(self, episodes: list[EpisodeRef], window: int = 33, horizon: int = 8, k: int = 16,
                 trail: int = 0, trail_stride: int = 4) -> None:
        self.episodes, self.window, self.horizon, self.k = episodes, int(window), int(horizon), int(k)
        self.trail, self.trail_stride = int(trail), int(trail_stride)  # model.trail: items gain trail keys
        self.chunks: list[tuple[int, int]] = []  # (episode, first window end t0)
        for e, ep in enumerate(episodes):
            if ep.plan_horizon and ep.plan_horizon != self.horizon:
                raise DemoFormatError(f"{ep.file}:/data/{ep.name} records plans of {ep.plan_horizon} waypoints; "
                                      f"this policy's horizon is {self.horizon}")
            self.chunks += [(e, t0) for t0 in range(0, max(self.windows_of(ep), 0), self.k)]
        self._files: dict[str, h5py.File] | None = None
        self._shapes = None

    def windows_of(self, ep: EpisodeRef) -> int:
        """Windows episode ``ep`` gives: T with recorded plans, T - H + 1 otherwise."""
        return ep.length if ep.plan_horizon else ep.length - self.horizon + 1

    @property
    def num_windows(self) -> int:
        return int(sum(max(self.windows_of(ep), 0) for ep in self.episodes))

    def __len__(self) -> int:
        return len(self.chunks)

    def _group(self, ep: EpisodeRef) -> h5py.Group:
        if self._files is None:
            self._files = {}
        if ep.file not in self._files:
            self._files[ep.file] = h5py.File(ep.file, "r")
        return self._files[ep.file]["data"][ep.name]

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        e, t0 = self.chunks[i]
        ep = self.episodes[e]
        where = f"{ep.file}:/data/{ep.name}, steps from {t0}"
        with reading(where):
            out = self._read(ep, t0)
        for key in ("points", "pose", "actions", "trail"):  # the trail reads poses from before the window
            if key in out and not np.isfinite(out[key]).all():
                raise DemoFormatError(f"{where}: {key} contains NaN or inf (a corrupt file)")
        return out

    def _read(self, ep: EpisodeRef, t0: int) -> dict[str, np.ndarray]:
        g = self._group(ep)
        w, h, k = self.window, self.horizon, self.k
        a, b = t0 - (w - 1), t0 + k  # observation steps [a, b)
        lo, hi = max(a, 0), min(b, ep.length)
        pts, img, pose = g["obs/points"], g["obs/image"], g["obs/pose"]
        n_pts, ih, iw = pts.shape[1], img.shape[1], img.shape[2]
        length = b - a
        out = {
            "points": np.zeros((length, n_pts, 3), np.float32),
            "image": np.zeros((length, ih, iw), np.uint8),
            "pose": np.zeros((length, 7), np.float32),
            "obs_valid": np.zeros(length, bool),
            "actions": np.zeros((k, h, 4), np.float32),
            "window_valid": np.zeros(k, bool),
        }
        out["points"][lo - a:hi - a] = pts[lo:hi]
        out["image"][lo - a:hi - a] = img[lo:hi]
        out["pose"][lo - a:hi - a] = pose[lo:hi]
        out["obs_valid"][lo - a:hi - a] = True
        if self.trail:  # each window's past positions, from the poses back to trail * stride steps before it
            first = max(t0 - self.trail * self.trail_stride, 0)
            ends = np.arange(t0, min(t0 + k, ep.length))
            out["trail"] = np.zeros((k, self.trail, TRAIL_FEATURES), np.float32)
            out["trail_valid"] = np.zeros((k, self.trail), bool)
            if len(ends):
                # the slice starts at the episode's first step or holds every step the trails reach
                tr, ok = trail_at(pose[first:ends[-1] + 1], ends - first, self.trail, self.trail_stride)
                out["trail"][:len(ends)], out["trail_valid"][:len(ends)] = tr, ok
        if ep.plan_horizon:
            plans = g["plans"][t0:min(t0 + k, ep.length)]
            out["actions"][:len(plans)] = plans
            out["window_valid"][:len(plans)] = True
            return out
        acts = g["actions"][t0:min(t0 + k + h - 1, ep.length)]
        for j in range(k):
            if t0 + j + h <= ep.length:
                out["actions"][j] = acts[j:j + h]
                out["window_valid"][j] = True
        return out

    def all_plans(self) -> tuple[np.ndarray, np.ndarray]:
        """Every full-horizon expert plan of these episodes (M, H, 4) with its current pose (M, 7), for
        the normalizer."""
        plans, poses = [], []
        for ep in self.episodes:
            n = self.windows_of(ep)
            if n <= 0:
                continue
            with reading(f"{ep.file}:/data/{ep.name}"), h5py.File(ep.file, "r") as f:
                g = f["data"][ep.name]
                acts, pose = g["plans" if ep.plan_horizon else "actions"][()], g["obs/pose"][()]
            if not (np.isfinite(acts).all() and np.isfinite(pose).all()):
                raise DemoFormatError(f"{ep.file}:/data/{ep.name}: actions or pose contain NaN or inf")
            plans.append(acts[:n] if ep.plan_horizon else  # n: the episode's length, ended at coverage or not
                         np.lib.stride_tricks.sliding_window_view(acts, (self.horizon, 4))[:n, 0])
            poses.append(pose[:n])
        if not plans:
            return np.zeros((0, self.horizon, 4), np.float32), np.zeros((0, 7), np.float32)
        return np.concatenate(plans), np.concatenate(poses)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_files"] = None  # handles never cross process boundaries
        return state


def collate(items: list[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    return {key: torch.from_numpy(np.stack([it[key] for it in items])) for key in items[0]}


def naive_windows(batch: dict[str, torch.Tensor], window: int) -> dict[str, torch.Tensor]:
    """Split a segment batch into one segment per window (K = 1): the naive per-window batch, used to
    check the shared encoding and as the benchmark's baseline."""
    s, k = batch["actions"].shape[:2]
    out: dict[str, list] = {key: [] for key in batch}
    for i in range(s):
        for j in range(k):
            sl = slice(j, j + window)
            for key in ("points", "image", "pose", "obs_valid"):
                out[key].append(batch[key][i, sl])
            for key in ("actions", "window_valid", "trail", "trail_valid"):
                if key in batch:
                    out[key].append(batch[key][i, j:j + 1])
    return {key: torch.stack(v) for key, v in out.items()}
