"""Small shared helpers."""

from __future__ import annotations

from tqdm.auto import tqdm


def progress(iterable=None, enabled: bool = True, **kwargs):
    """A tqdm bar that stays quiet when stderr is not a terminal (CI, logs) or when disabled."""
    kwargs.setdefault("mininterval", 0.5)
    kwargs.setdefault("dynamic_ncols", True)
    return tqdm(iterable, disable=None if enabled else True, **kwargs)


def resolve_device(name: str = "auto"):
    """``auto`` -> cuda if available, else cpu (logged once by the caller); anything else as given."""
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(name)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError(f"device {name!r} requested but CUDA is not available")
    return dev


def step_seed(*parts: int) -> int:
    """A 63-bit seed from integers (run seed, step, rank, ...): stable, order-sensitive."""
    import numpy as np

    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(2, np.uint64)[0] >> np.uint64(1))
