"""Load a caveat LeRobot export with LeRobot's own ``LeRobotDataset`` and compare frames with the demo files.

Run it from a virtual environment that has LeRobot (docs/data.md, "LeRobot" says how to make one;
caveat itself need not be installed there: this reads the demo files with h5py)::

    /tmp/lerobot-venv/bin/python scripts/check_lerobot_export.py lerobot/caveat_small [--frames 3]

For the first, middle and last frames of every episode (``--frames`` per episode, spread evenly), it
reads the frame through ``LeRobotDataset[i]`` and the same step of the demo file named by the
episode's ``source_file`` / ``source_demo`` (meta/episodes), and compares the action, executed
waypoint, pose, points, camera (LeRobot gives a float image in [0, 1], (C, H, W)), look-ahead, reward
and done. Prints one line, ``OK: ...`` or ``FAIL: ...``, and exits 0 or 1.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import h5py
import numpy as np


def _rewards(coverage: np.ndarray) -> np.ndarray:
    """caveat's rewards: coverage gain per step, the first step's counted from 0."""
    return np.diff(np.asarray(coverage, np.float64), prepend=0.0)


def check(root: Path, frames: int = 3) -> tuple[bool, str]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(repo_id=f"caveat/{root.name}", root=root)
    eps = ds.meta.episodes
    checked, bad = 0, []
    for e in range(ds.meta.total_episodes):
        row = eps[e]
        src, demo = row["source_file"], row["source_demo"]
        if not Path(src).is_file():
            return False, f"episode {e}: its source_file {src} is not there"
        lo, hi = int(row["dataset_from_index"]), int(row["dataset_to_index"])
        with h5py.File(src, "r") as f:
            g = f[f"data/{demo}"]
            steps = sorted({int(round(s)) for s in np.linspace(0, hi - lo - 1, max(frames, 1))})
            for t in steps:
                item = ds[lo + t]
                want = {
                    "action": g["actions"][t],
                    "action.executed": g["executed"][t] if "executed" in g else g["actions"][t],
                    "observation.state": g["obs/pose"][t],
                    "observation.points": g["obs/points"][t].astype(np.float32),
                    "observation.images.camera": g["obs/image"][t][None] / 255.0,
                    "next.reward": _rewards(g["coverage"][()])[t],
                    "next.done": t == hi - lo - 1,
                }
                if "action.plan" in ds.features:
                    want["action.plan"] = g["plans"][t]
                for k, v in want.items():
                    got = np.asarray(item[k].numpy() if hasattr(item[k], "numpy") else item[k], np.float64)
                    if got.shape != np.shape(v) and got.size == np.size(v):
                        got = got.reshape(np.shape(v))
                    if got.shape != np.shape(v) or not np.allclose(got, np.asarray(v, np.float64), atol=1e-4):
                        bad.append(f"episode {e} ({Path(src).name}:{demo}) step {t} {k}")
                if int(item["episode_index"]) != e or int(item["frame_index"]) != t:
                    bad.append(f"episode {e} step {t}: episode_index/frame_index")
                checked += 1
    if bad:
        return False, f"{len(bad)} differences in {checked} frames, first: {bad[0]}"
    return True, (f"LeRobotDataset loaded {root} ({ds.meta.total_episodes} episodes, {ds.num_frames} frames, "
                  f"codebase {ds.meta.info['codebase_version']}); {checked} frames equal their demo files' steps")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("export_dir", type=Path)
    p.add_argument("--frames", type=int, default=3, help="frames compared per episode (default 3)")
    a = p.parse_args(argv)
    try:
        ok, line = check(a.export_dir.resolve(), a.frames)
    except ImportError as e:
        ok, line = False, f"cannot import LeRobot ({e}): run this with the LeRobot virtual environment's python"
    except Exception as e:  # noqa: BLE001  (the verdict line is the point: say what broke)
        ok, line = False, f"{type(e).__name__}: {e}"
    print(("OK: " if ok else "FAIL: ") + line)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
