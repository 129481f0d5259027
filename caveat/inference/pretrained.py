"""Shipped, self-describing policies (docs/policy.md, "Pretrained policies").

A policy folder holds everything needed to plan, and nothing executable::

    assets/policies/<name>/
        model.safetensors   the weights (EMA when the run had them) and the action normaliser's buffers
        policy.json         model config, the data it was trained on (shapes, fingerprint), provenance
        reference.npz       a fixed observation sequence and the plans the planner gave for it
        README.md           the model card: data, commands, training cost, evaluation figures

``caveat.load_policy("caveat-small")`` loads a shipped policy by name, ``caveat.load_policy(PATH)`` a
policy folder, a checkpoint file or a training run (:mod:`caveat.train.sources` resolves them). Export a
checkpoint with ``python -m caveat.inference.pretrained RUN_OR_CHECKPOINT OUT_DIR``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from caveat.errors import user_errors
from caveat.train.checkpoint import POLICY_FORMAT as FORMAT
from caveat.train.checkpoint import POLICY_META as META
from caveat.train.checkpoint import POLICY_WEIGHTS as WEIGHTS
from caveat.train.sources import load_policy

REFERENCE = "reference.npz"


# ---------------------------------------------------------------------------------------------
# reference plans: the planner's output on a fixed observation sequence


def reference_observations(data: dict, steps: int = 3, seed: int = 0) -> list[dict]:
    """A fixed, seeded sequence of observations of the shapes the policy was trained on: a UAV moving
    forward along a corridor (points on two walls, a gradient image), so the plans are meaningful."""
    rng = np.random.default_rng(seed)
    n = int(data.get("points_shape", [1024, 3])[0])
    h, w = (int(x) for x in data.get("image_shape", [100, 160]))
    obs = []
    for t in range(steps):
        x = rng.uniform(-1.0, 5.0, n)
        side = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        pts = np.stack([x, side * 1.2 + rng.normal(0, 0.01, n), rng.uniform(-1.0, 1.5, n)], 1).astype(np.float32)
        img = np.clip(np.linspace(40, 200, w)[None] + rng.normal(0, 8, (h, w)), 0, 255).astype(np.uint8)
        pose = np.array([0.6 * t, 0.0, 1.2, 1.0, 0.0, 0.0, 0.0], np.float32)
        obs.append({"points": pts, "image": img, "pose": pose})
    return obs


def reference_plans(policy, obs: list[dict], seed: int = 0) -> np.ndarray:
    """The default receding-horizon planner's plans (steps, H, 4) for ``obs``, from a seeded reset."""
    from caveat.inference.receding_horizon import RecedingHorizonPlanner

    planner = RecedingHorizonPlanner(policy)
    planner.reset(seed=seed)
    return np.stack([planner.act(o) for o in obs])


# ---------------------------------------------------------------------------------------------
# export


def export_policy(source: str | Path, out: str | Path, card: str | None = None,
                  extra: dict[str, Any] | None = None) -> Path:
    """Write the policy of a checkpoint or run ``source`` as a policy folder ``out`` (see the module
    docstring); ``card`` becomes its README.md, ``extra`` is merged into policy.json."""
    from safetensors.torch import save_file

    from caveat.train.checkpoint import load_checkpoint

    ckpt = load_checkpoint(source)
    key = "ema" if ckpt.get("ema") is not None else "model"
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    save_file({k: v.contiguous() for k, v in ckpt[key].items()}, str(out / WEIGHTS))
    (out / WEIGHTS).chmod(0o644)  # safetensors writes owner-only files
    data = ckpt.get("data", {})
    meta = {"format": FORMAT, "model": ckpt["config"]["model"], "weights": key, "step": int(ckpt["step"]),
            "data": data, "train": ckpt["config"].get("train", {}), **(extra or {})}
    (out / META).write_text(json.dumps(meta, indent=1, sort_keys=True, default=str) + "\n")
    policy = load_policy(out)
    obs = reference_observations(data)
    np.savez_compressed(out / REFERENCE, plans=reference_plans(policy, obs),
                        **{f"{k}_{t}": o[k] for t, o in enumerate(obs) for k in o})
    if card is not None:
        (out / "README.md").write_text(card)
    return out


def load_reference(folder: Path) -> tuple[list[dict], np.ndarray]:
    with np.load(folder / REFERENCE) as z:
        steps = len(z["plans"])
        obs = [{k: z[f"{k}_{t}"] for k in ("points", "image", "pose")} for t in range(steps)]
        return obs, z["plans"]


@user_errors
def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m caveat.inference.pretrained",
                                 description="Export a training run or checkpoint as a shipped policy folder.")
    ap.add_argument("source", help="training run, its checkpoints folder, or a checkpoint file")
    ap.add_argument("out", help="policy folder to write, e.g. assets/policies/caveat-small")
    ap.add_argument("--card", help="model card (Markdown) to copy in as README.md")
    a = ap.parse_args(argv)
    card = Path(a.card).read_text() if a.card else None
    out = export_policy(a.source, a.out, card)
    size = sum(f.stat().st_size for f in out.iterdir()) / 2**20
    print(f"wrote {out} ({size:.1f} MiB): {', '.join(sorted(f.name for f in out.iterdir()))}")


if __name__ == "__main__":
    main()
