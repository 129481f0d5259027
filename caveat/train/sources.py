"""Where a policy comes from, in one place (docs/policy.md, "Loading a policy").

A policy *source* is any of:

- a shipped policy's name, e.g. ``caveat-small`` (a folder of ``assets/policies/``);
- a policy folder (``model.safetensors`` + ``policy.json``: caveat.inference.pretrained writes them);
- a training run (its newest intact checkpoint), its ``checkpoints/`` folder, or a runs directory
  (the run its ``latest`` pointer names);
- a checkpoint file (``step_<n>.pt``).

:func:`load_policy` loads any of them (``caveat.load_policy`` is this function), :func:`locate` says
which one a string names, and :func:`initial_weights` gives the weights a fine-tune starts from. Every
entry point resolves its ``checkpoint=`` / ``policy=`` / ``init_from=`` through this module.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import torch

from caveat.errors import CheckpointError
from caveat.train.checkpoint import (
    POLICY_WEIGHTS,
    build_policy,
    load_checkpoint,
    read_policy_folder,
)

POLICY_DIR = Path(__file__).resolve().parents[2] / "assets" / "policies"


def shipped() -> list[str]:
    """Names of the policies shipped in ``assets/policies``."""
    return sorted(p.name for p in POLICY_DIR.glob("*") if (p / POLICY_WEIGHTS).is_file()) if POLICY_DIR.is_dir() else []


def policy_folder(source: str | Path) -> Path | None:
    """The policy folder ``source`` names (a shipped name or a folder with ``model.safetensors``), or None
    when it names something else (a checkpoint or a run)."""
    p = Path(source)
    if (p / POLICY_WEIGHTS).is_file():
        return p
    if "/" not in str(source) and (POLICY_DIR / str(source) / POLICY_WEIGHTS).is_file():
        return POLICY_DIR / str(source)
    return None


@dataclass(frozen=True)
class Source:
    """What a source string names: ``kind`` ``folder`` (a policy folder, shipped ones included) or
    ``checkpoint`` (a checkpoint file, or a run / checkpoints folder / runs directory holding them), and
    the ``path`` it resolves to (for a checkpoint source: as given; the file is chosen when loading)."""

    kind: Literal["folder", "checkpoint"]
    path: Path


def locate(source: str | Path) -> Source:
    """The :class:`Source` of ``source``; a :class:`~caveat.errors.CheckpointError` naming the shipped
    policies when it names nothing that exists."""
    folder = policy_folder(source)
    if folder is not None:
        return Source("folder", folder)
    p = Path(source)
    if not p.exists():
        names = ", ".join(shipped()) or "none"
        raise CheckpointError(f"no policy {str(source)!r}: not a shipped policy (shipped: {names}), nor a "
                              "policy folder, checkpoint or run")
    return Source("checkpoint", p)


def load_policy(source: str | Path, ema: bool = True, device: str | torch.device = "cpu"):
    """The policy of ``source`` (a shipped name, a policy folder, a training run or a checkpoint file; see
    the module docstring), rebuilt from its own description (model config, normaliser, weights), in eval
    mode on ``device``. For a checkpoint, ``ema`` picks its EMA weights when it has them (a policy folder
    holds one set: the run's EMA weights when it had them). The result's ``checkpoint`` attribute records
    the path, step, weights and training data."""
    src = locate(source)
    if src.kind == "folder":
        meta, state = read_policy_folder(src.path)
        info = {"path": str(src.path), "step": meta.get("step"), "weights": meta.get("weights", "ema"),
                "data": meta.get("data", {})}
        return build_policy(meta["model"], state, str(src.path / POLICY_WEIGHTS), info, device)
    ckpt = load_checkpoint(src.path, map_location="cpu")
    key = "ema" if ema and ckpt.get("ema") is not None else "model"
    info = {"path": ckpt["path"], "step": ckpt["step"], "weights": key, "data": ckpt.get("data", {})}
    return build_policy(ckpt["config"]["model"], ckpt[key], f"{ckpt['path']} [{key}]", info, device)


def initial_weights(source: str | Path) -> tuple[dict[str, Any], dict[str, torch.Tensor], str]:
    """``(model config, weights, where)`` to start a run from (``init_from``): a policy folder's weights
    (a shipped name included), or a checkpoint's / run's EMA weights (its model weights when it has no
    EMA)."""
    src = locate(source)
    if src.kind == "folder":
        meta, state = read_policy_folder(src.path)
        return meta["model"], state, str(src.path)
    ckpt = load_checkpoint(src.path)
    key = "ema" if ckpt.get("ema") is not None else "model"
    return ckpt["config"]["model"], ckpt[key], f"{ckpt['path']} [{key}]"
