"""Average the weights of two training runs of the same model into a new run folder (a "model soup").

    python scripts/average_weights.py runs/big_noise runs/big_noise2 runs/soup [--alpha 0.5]

Both runs' last checkpoints must hold the same model; the new run's checkpoint holds
``alpha * A + (1 - alpha) * B`` of their EMA weights (the weights evaluation and export use), as
both its model and its EMA weights. Buffers such as the action normaliser must be equal in both, as
they are when B was fine-tuned from A with ``init_from``. It keeps B's configuration, data
fingerprint and step count. It evaluates and exports like any run; it holds no optimizer state, so
``resume=true`` refuses it with a message. Used for
the `caveat-small` v2 candidate in docs/results.md.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import torch

from caveat.errors import CaveatError
from caveat.train.checkpoint import load_checkpoint, save_checkpoint


def average(a: dict, b: dict, alpha: float, what: str) -> dict:
    if a.keys() != b.keys():
        raise SystemExit(f"error: the runs' {what} weights differ in their keys: not the same model")
    out = {}
    for k in a:
        if a[k].shape != b[k].shape:
            raise SystemExit(f"error: {what}.{k} has shape {tuple(a[k].shape)} in one run and {tuple(b[k].shape)} "
                             "in the other")
        if a[k].is_floating_point() and "normalizer" not in k:
            out[k] = alpha * a[k] + (1 - alpha) * b[k]
        elif torch.equal(a[k], b[k]) or (a[k].is_floating_point() and torch.allclose(a[k], b[k], atol=1e-4)):
            out[k] = b[k]  # equal (a normaliser recomputed from the data agrees to float32 rounding)
        else:
            raise SystemExit(f"error: {what}.{k} differs between the runs and cannot be averaged")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_a")
    ap.add_argument("run_b")
    ap.add_argument("out")
    ap.add_argument("--alpha", type=float, default=0.5, help="weight of run A (default 0.5)")
    args = ap.parse_args()
    if not 0 <= args.alpha <= 1:
        raise SystemExit(f"error: --alpha must lie in [0, 1], got {args.alpha}")
    try:
        a, b = load_checkpoint(args.run_a), load_checkpoint(args.run_b)
    except CaveatError as e:
        raise SystemExit(f"error: {e}") from None
    out = Path(args.out)
    if (out / "checkpoints").exists():
        raise SystemExit(f"error: {out} already holds checkpoints")
    payload = {k: v for k, v in b.items() if k not in ("format_version", "step", "path")}
    key = "ema" if a.get("ema") is not None and b.get("ema") is not None else "model"
    payload["model"] = payload["ema"] = average(a[key], b[key], args.alpha, key)  # the weights that evaluate
    payload.pop("optimizer", None)  # a soup is not a training state to resume
    payload.pop("scheduler", None)
    out.mkdir(parents=True, exist_ok=True)
    for name in ("config.yaml",):
        if (Path(args.run_b) / name).is_file():
            shutil.copy(Path(args.run_b) / name, out / name)
    path = save_checkpoint(out, int(b["step"]), payload)
    print(f"wrote {path}: {args.alpha:g} x {a['path']} + {1 - args.alpha:g} x {b['path']}")


if __name__ == "__main__":
    main()
