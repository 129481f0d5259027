"""Small shared helpers."""

from __future__ import annotations

from contextlib import contextmanager, suppress
from pathlib import Path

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


def native_bf16(device) -> bool:
    """Whether ``device`` computes bfloat16 natively: CUDA with bf16, or a CPU with AMX or AVX512-BF16
    (elsewhere bf16 is emulated and slower than float32)."""
    import torch

    if device.type == "cuda":  # Ampere (compute capability 8.0) and newer; older GPUs emulate bf16
        return torch.cuda.get_device_capability(device) >= (8, 0)
    if device.type != "cpu":
        return False
    probes = [getattr(torch.cpu, name, None) for name in ("_is_amx_tile_supported", "_is_avx512_bf16_supported")]
    return any(bool(p()) for p in probes if p is not None)


def resolve_precision(name: str, device):
    """``train.precision`` -> the autocast dtype (``torch.bfloat16``) or None (float32)."""
    import torch

    if name not in ("fp32", "bf16", "auto"):
        raise ValueError(f"precision must be fp32, bf16 or auto, got {name!r}")
    if name == "auto":
        name = "bf16" if native_bf16(device) else "fp32"
    return torch.bfloat16 if name == "bf16" else None


_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4  # mallopt parameters (glibc's malloc.h)


def reuse_freed_memory() -> bool:
    """Keep freed heap memory in this process for the next allocation (glibc only; True if applied).

    glibc serves every allocation above its mmap threshold (128 KiB to 32 MiB, adaptive) with a fresh
    ``mmap`` and unmaps it on free, so each training step pays page faults and kernel zeroing for the
    same activation tensors again (a third of the training benchmark's process time was system time).
    This serves all allocations from the heap and never trims it: the process keeps its peak memory
    (a few GiB for ``model=small``) and reuses it. Process-wide and not undone; a no-op elsewhere.
    """
    import ctypes
    import ctypes.util
    import platform

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return False
    # mallopt takes a C int: -1 is glibc's "never trim" (a large Python int would wrap to 0, "always")
    return bool(libc.mallopt(_M_MMAP_MAX, 0)) and bool(libc.mallopt(_M_TRIM_THRESHOLD, -1))


def step_seed(*parts: int) -> int:
    """A 63-bit seed from integers (run seed, step, rank, ...): stable, order-sensitive."""
    import numpy as np

    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(2, np.uint64)[0] >> np.uint64(1))


@contextmanager
def exclusive_lock(target: str | Path, what: str = "another process"):
    """Hold an exclusive advisory lock (``fcntl.flock``) on ``<target>.lock`` for the ``with`` block;
    the lock file holds the owner's pid. A second holder gets a :class:`~caveat.errors.LockedError`
    naming ``target`` and that pid, at once (no waiting). The lock dies with its process, so a
    ``kill -9`` never leaves a stale lock behind."""
    import fcntl
    import os

    from caveat.errors import LockedError

    path = Path(str(target) + ".lock")
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise LockedError(f"{what} is writing {target} (pid {owner}); wait for it to finish, or choose "
                              "another output") from None
        try:  # the file may have been removed by its previous owner after we opened it: lock the new one
            if os.fstat(fd).st_ino == os.stat(path).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        with suppress(FileNotFoundError):
            path.unlink()  # still holding the lock: a waiter that opened the old file retries on the new one
        os.close(fd)


def episode_seed(run_seed: int, index: int) -> int:
    """The seed of episode (or trial) ``index`` of a run with seed ``run_seed`` (stable across versions):
    collection and evaluation derive every scene and start from it."""
    import numpy as np

    return int(np.random.SeedSequence([int(run_seed), int(index)]).generate_state(1)[0])
