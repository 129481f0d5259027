"""Self-describing checkpoints: weights, EMA weights, normalizer, resolved config, shapes and the
training state, in ``<run>/checkpoints/step_<n>.pt`` with a ``last`` pointer file. Saved with
``torch.save`` of plain containers (tensors, numbers, strings, lists, dicts) and always loaded with
``torch.load(weights_only=True)``: no pickled code."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path
from typing import Any

import torch

from caveat.errors import CheckpointError

FORMAT_VERSION = 1
# a policy folder (written by caveat.inference.pretrained, read by caveat.train.sources): safetensors
# weights and a JSON description
POLICY_FORMAT = "caveat-policy/1"
POLICY_WEIGHTS, POLICY_META = "model.safetensors", "policy.json"


def checkpoint_dir(run_dir: str | Path) -> Path:
    return Path(run_dir) / "checkpoints"


def save_checkpoint(run_dir: str | Path, step: int, payload: dict[str, Any], keep: int = 3) -> Path:
    """Write ``payload`` as step ``step`` atomically, point ``last`` at it, keep the newest ``keep``."""
    d = checkpoint_dir(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"step_{step:08d}.pt"
    tmp = path.with_suffix(".tmp")
    torch.save({"format_version": FORMAT_VERSION, "step": int(step), **payload}, tmp)
    os.replace(tmp, path)
    (d / "last.tmp").write_text(path.name)
    os.replace(d / "last.tmp", d / "last")
    for old in sorted(d.glob("step_*.pt"))[:-keep]:
        old.unlink()
    return path


def resolve(path: str | Path) -> Path:
    """A checkpoint file, a run directory (its ``last`` checkpoint), its ``checkpoints`` folder, or a
    runs directory (the run its ``latest`` pointer names)."""
    p = Path(path)
    if p.is_dir() and (p / "latest").is_file() and not (p / "last").exists():
        p = p / (p / "latest").read_text().strip()
    if p.is_dir():
        d = p if (p / "last").exists() else checkpoint_dir(p)
        steps = sorted(d.glob("step_*.pt"))
        if not (d / "last").exists() and not steps:
            raise CheckpointError(f"no checkpoint in {p} (no 'last' pointer)")
        name = (d / "last").read_text().strip() if (d / "last").exists() else ""
        if not name or not (d / name).is_file():  # a torn or stale pointer: the newest checkpoint file
            if not steps:
                raise CheckpointError(f"no checkpoint in {p} ('last' names {name!r}, which does not exist)")
            print(f"warning: {d / 'last'} names {name!r}, which does not exist; using {steps[-1].name}",
                  file=sys.stderr)
            name = steps[-1].name
        p = d / name
    if not p.is_file():
        raise CheckpointError(f"no checkpoint at {p}")
    return p


def usable(path: str | Path) -> str:
    """The checkpoint file :func:`load_checkpoint` would use for ``path`` (a run: its newest intact one)."""
    return load_checkpoint(path)["path"]


def _unreadable(p: Path, e: Exception) -> str:
    """The message for a file ``torch.load(weights_only=True)`` refused. Torch's own advice for a file
    of pickled objects (retry with ``weights_only=False``, i.e. run the file's code) is never passed on:
    a caveat checkpoint holds only plain containers, so such a file is not one."""
    text = str(e)
    if "weights_only" not in text and "WeightsUnpickler" not in text:
        return f"cannot read checkpoint {p}: {text}"
    found = re.search(r"GLOBAL ([\w.]+)", text)
    if found:
        return (f"{p} is not a caveat checkpoint: it holds Python objects ({found.group(1)}), and a caveat "
                "checkpoint holds only tensors, numbers, strings, lists and dicts (caveat never runs code "
                "from a checkpoint)")
    detail = re.search(r"WeightsUnpickler error:\s*([^\n]+)", text)
    return (f"{p} is not a caveat checkpoint (or is damaged): it does not read as tensors and plain values"
            + (f" ({detail.group(1).strip()})" if detail else ""))


def _read(p: Path, map_location) -> dict[str, Any]:
    try:
        ckpt = torch.load(p, map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises several kinds for truncated or foreign files
        raise CheckpointError(_unreadable(p, e)) from e
    if not isinstance(ckpt, dict) or ckpt.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{p} is not a caveat checkpoint (format_version {FORMAT_VERSION})")
    for key in ("model", "ema"):
        state = ckpt.get(key)
        if state is None:
            continue
        if not isinstance(state, dict):
            raise CheckpointError(f"{p}: [{key}] is not a state dict")
        for name, v in state.items():
            if torch.is_tensor(v) and v.is_floating_point() and not bool(torch.isfinite(v).all()):
                n = int((~torch.isfinite(v)).sum())
                raise CheckpointError(f"{p}: tensor {key}.{name} has {n} NaN/inf values of {v.numel()}: the "
                                      "weights are corrupt (or training diverged before this save)")
    ckpt["path"] = str(p)
    return ckpt


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint (see :func:`resolve` for what ``path`` may name), refusing foreign files and
    non-finite weights. Where ``path`` names a run (not a file) and its newest checkpoint is
    unreadable, e.g. truncated by a crash during the save, the newest intact one is used, and a
    warning says so (``fallback_from`` in the result names the skipped file)."""
    p = resolve(path)
    try:
        return _read(p, map_location)
    except CheckpointError as e:
        if Path(path).is_file():
            raise
        for older in sorted(p.parent.glob("step_*.pt"), reverse=True):
            if older.name >= p.name:  # only checkpoints saved before the broken one
                continue
            try:
                ckpt = _read(older, map_location)
            except CheckpointError:
                continue
            print(f"warning: {e}; using the newest intact checkpoint, {older.name}", file=sys.stderr)
            ckpt["fallback_from"] = str(p)
            return ckpt
        raise CheckpointError(f"{e}; no older intact checkpoint in {p.parent}") from e


def state_shapes(state: dict[str, torch.Tensor]) -> dict[str, list[int]]:
    return {k: list(v.shape) for k, v in state.items()}


def check_shapes(expected: dict[str, list[int]], state: dict[str, torch.Tensor], what: str) -> None:
    got = state_shapes(state)
    missing = sorted(set(expected) - set(got))
    extra = sorted(set(got) - set(expected))
    wrong = sorted(k for k in set(expected) & set(got) if expected[k] != got[k])
    if missing or extra or wrong:
        detail = "; ".join(filter(None, [
            f"missing {missing[:4]}" if missing else "", f"unexpected {extra[:4]}" if extra else "",
            ", ".join(f"{k}: checkpoint {got[k]} vs model {expected[k]}" for k in wrong[:4])]))
        raise CheckpointError(f"{what} does not match the model: {detail}")


def build_policy(model_cfg: dict[str, Any], state: dict[str, torch.Tensor], where: str, info: dict[str, Any],
                 device: str | torch.device = "cpu"):
    """The :class:`DiffusionPolicy` of ``model_cfg`` with the weights ``state`` (checked against its
    shapes; ``where`` names their file in errors), in eval mode on ``device``, with ``info`` as its
    ``checkpoint`` record (path, step, weights, data)."""
    from omegaconf import OmegaConf

    from caveat.models.configuration import ModelConfig
    from caveat.models.policy import DiffusionPolicy

    try:
        mcfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(ModelConfig), model_cfg))
    except Exception as e:
        raise CheckpointError(f"{where}: its model config does not fit this caveat ({e})") from e
    policy = DiffusionPolicy(mcfg)
    check_shapes({k: list(v.shape) for k, v in policy.state_dict().items()}, state, where)
    policy.load_state_dict(state)
    policy.eval().to(device)
    policy.checkpoint = info
    return policy


def read_policy_folder(folder: str | Path) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """``(description, weights)`` of a policy folder (``policy.json``, ``model.safetensors``: no pickle),
    refusing unreadable, foreign or non-finite contents by name."""
    import json

    from safetensors import SafetensorError
    from safetensors.torch import load_file

    folder = Path(folder)
    meta_path = folder / POLICY_META
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{meta_path}: unreadable policy description ({e})") from e
    if meta.get("format") != POLICY_FORMAT:
        raise CheckpointError(f"{meta_path}: format {meta.get('format')!r}, this caveat reads {POLICY_FORMAT!r}")
    try:
        state = load_file(str(folder / POLICY_WEIGHTS))
    except (OSError, SafetensorError) as e:
        raise CheckpointError(f"{folder / POLICY_WEIGHTS}: unreadable weights, the file is truncated or corrupt "
                              f"({e})") from e
    bad = sorted(k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all()))
    if bad:
        raise CheckpointError(f"{folder / POLICY_WEIGHTS}: non-finite values in {bad[:4]}: the weights are corrupt")
    return meta, state
