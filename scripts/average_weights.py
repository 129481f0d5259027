"""Average the weights of training runs of the same model into a new run folder (a "model soup").

    python scripts/average_weights.py runs/big_noise runs/big_noise2 runs/soup [--alpha 0.5]
    python scripts/average_weights.py runs/a runs/b runs/c runs/soup3 [--weights 1 1 1]

Every run's last checkpoint must hold the same model. The new run's checkpoint holds the weighted
mean of their EMA weights (the weights evaluation and export use), as both its model and its EMA
weights: ``alpha * A + (1 - alpha) * B`` for two runs, or ``sum_i w_i * run_i / sum_i w_i`` with
``--weights`` (default: equal weights). Buffers such as the action normaliser must be equal in all
runs, as they are when the runs were fine-tuned from one initialisation with ``init_from``. It
keeps the last run's configuration, data fingerprint and step count. It evaluates and exports like
any run; it holds no optimizer state, so ``resume=true`` refuses it with a message. Used for the
`caveat-small` v2 candidate (docs/studies/v2-v3-twice-the-data.md) and the three-seed soup
(docs/studies/v9-soup.md).
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
from pathlib import Path

import torch

from caveat.errors import CaveatError
from caveat.train.checkpoint import load_checkpoint, save_checkpoint


def average(states: list[dict], weights: list[float], what: str) -> dict:
    """The weighted mean of ``states`` (weights summing to 1); non-float or normaliser entries must agree."""
    first = states[0]
    for i, s in enumerate(states[1:], start=2):
        if s.keys() != first.keys():
            raise SystemExit(f"error: run 1 and run {i} differ in their {what} weights' keys: not the same model")
    out = {}
    for k, ref in first.items():
        for i, s in enumerate(states[1:], start=2):
            if s[k].shape != ref.shape or s[k].dtype != ref.dtype:
                raise SystemExit(f"error: {what}.{k} is {ref.dtype} {tuple(ref.shape)} in run 1 and "
                                 f"{s[k].dtype} {tuple(s[k].shape)} in run {i}: not the same model")
        if ref.is_floating_point() and "normalizer" not in k:
            out[k] = sum(w * s[k].double() for w, s in zip(weights, states, strict=True)).to(ref.dtype)
            continue
        for i, s in enumerate(states[1:], start=2):
            same = torch.equal(ref, s[k]) or (ref.is_floating_point() and torch.allclose(ref, s[k], atol=1e-4))
            if not same:  # (a normaliser recomputed from the same data agrees to float32 rounding)
                raise SystemExit(f"error: {what}.{k} differs between run 1 and run {i} and cannot be averaged")
        out[k] = states[-1][k]
    return out


def soup_weights(n_runs: int, alpha: float | None, weights: list[float] | None) -> list[float]:
    """Normalised weights of the runs, from ``--alpha`` (two runs) or ``--weights`` (any number)."""
    if n_runs < 2:
        raise SystemExit(f"error: a soup needs at least two runs, got {n_runs}")
    if alpha is not None and weights is not None:
        raise SystemExit("error: give --alpha or --weights, not both")
    if alpha is not None:
        if n_runs != 2:
            raise SystemExit(f"error: --alpha weighs two runs; for {n_runs} runs use --weights")
        if not 0 <= alpha <= 1:
            raise SystemExit(f"error: --alpha must lie in [0, 1], got {alpha}")
        return [alpha, 1 - alpha]
    if weights is None:
        return [1 / n_runs] * n_runs
    if len(weights) != n_runs:
        raise SystemExit(f"error: --weights has {len(weights)} values for {n_runs} runs")
    top = max(weights) if all(math.isfinite(w) for w in weights) else math.nan
    if not (math.isfinite(top) and top > 0) or any(w < 0 for w in weights):
        raise SystemExit(f"error: --weights must be finite and non-negative with a positive sum, got {weights}")
    scaled = [w / top for w in weights]  # no overflow of the sum
    return [w / sum(scaled) for w in scaled]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="two or more run folders, then the new run folder")
    ap.add_argument("--alpha", type=float, default=None, help="two runs: weight of the first (default 0.5)")
    ap.add_argument("--weights", type=float, nargs="+", default=None, help="one weight per run (default: equal)")
    args = ap.parse_args(argv)
    if len(args.runs) < 3:
        raise SystemExit("error: give at least two run folders and the new run folder")
    *runs, out = args.runs
    weights = soup_weights(len(runs), args.alpha, args.weights)
    out = Path(out)
    if (out / "checkpoints").exists():
        raise SystemExit(f"error: {out} already holds checkpoints")
    try:
        payloads = [load_checkpoint(r) for r in runs]
    except CaveatError as e:
        raise SystemExit(f"error: {e}") from None
    files = [str(Path(p["path"]).resolve()) for p in payloads]
    if len(set(files)) != len(files):  # also a run named once as a folder and once by its checkpoint
        raise SystemExit("error: a run is named twice: " + ", ".join(runs))
    last = payloads[-1]
    for i, p in enumerate(payloads[:-1], start=1):  # keys no weight shows (the trail's stride) must agree too
        model, ref = p["config"].get("model", {}), last["config"].get("model", {})
        differs = sorted(k for k in set(model) | set(ref) if k != "window" and model.get(k) != ref.get(k))
        if differs:
            raise SystemExit(f"error: run {i} and run {len(payloads)} differ in model {differs}: not the same model")
    payload = {k: v for k, v in last.items() if k not in ("format_version", "step", "path")}
    key = "ema" if all(p.get("ema") is not None for p in payloads) else "model"
    if key == "model":
        print("warning: a run holds no EMA weights, so the runs' raw model weights are averaged", file=sys.stderr)
    payload["model"] = payload["ema"] = average([p[key] for p in payloads], weights, key)  # the weights that evaluate
    payload.pop("optimizer", None)  # a soup is not a training state to resume
    payload.pop("scheduler", None)
    out.mkdir(parents=True, exist_ok=True)
    if (Path(runs[-1]) / "config.yaml").is_file():
        shutil.copy(Path(runs[-1]) / "config.yaml", out / "config.yaml")
    path = save_checkpoint(out, int(last["step"]), payload)
    print(f"wrote {path}: " + " + ".join(f"{w:.4g} x {p['path']}" for w, p in zip(weights, payloads, strict=True)))


if __name__ == "__main__":
    main()
