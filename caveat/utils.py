"""Small shared helpers."""

from __future__ import annotations

from tqdm.auto import tqdm


def progress(iterable=None, enabled: bool = True, **kwargs):
    """A tqdm bar that stays quiet when stderr is not a terminal (CI, logs) or when disabled."""
    kwargs.setdefault("mininterval", 0.5)
    kwargs.setdefault("dynamic_ncols", True)
    return tqdm(iterable, disable=None if enabled else True, **kwargs)
