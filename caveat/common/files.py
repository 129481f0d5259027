"""Outputs that are never left half-written: a folder checked writable before a long job fills it, and
files written whole or not at all (a temporary file beside the target, renamed over it).

A failure (no permission, a path through a file, a full disk) is an :class:`~caveat.errors.OutputError`
naming the path and the setting that chose it, not a traceback after the work is done.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from caveat.errors import OutputError


def _why(e: OSError) -> str:
    return e.strerror or type(e).__name__


def writable_dir(path: str | Path, key: str) -> Path:
    """``path`` as a folder that exists (made with its parents) and takes a new file; else an
    :class:`OutputError` naming ``key``, the setting that chose it (``--out``, ``record_dir``, ...)."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputError(f"{key} {path} cannot be written ({_why(e)}): choose another folder") from None
    return path


def write_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` whole or not at all: into a temporary file in the same folder, then
    renamed over ``path``. On failure (a full disk) the temporary file is removed and ``path`` is as it was."""
    path, tmp = Path(path), None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"cannot write {path} ({_why(e)}): nothing was written there") from None
    return path
