"""The project's error types: every problem a user can cause raises one of these, with a message that
names the file, field or key at fault (docs/reliability.md lists them).

Each type also derives from the built-in exception it refines (``ValueError``, ``FileNotFoundError``,
...), so ``except ValueError`` keeps working. The command-line entry points print a
:class:`CaveatError` as one line, ``error: <message>``, and exit with status 2
(:func:`user_errors`); ``HYDRA_FULL_ERROR=1`` shows the traceback instead. Anything else that
escapes is a bug in caveat, and is reported with its traceback.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from typing import Any


class CaveatError(Exception):
    """A problem with the user's input (configuration, files, observations), not a bug."""


class ConfigError(CaveatError, ValueError):
    """A configuration value is out of range, of the wrong type, or inconsistent with another."""


class DemoFormatError(CaveatError, ValueError):
    """A file is not a valid caveat demo file (foreign, corrupt, truncated or wrong layout)."""


class DataNotFoundError(CaveatError, FileNotFoundError):
    """No demo file (or no scene file) where the configuration points."""


class CheckpointError(CaveatError, ValueError):
    """A checkpoint is missing, unreadable, non-finite, or does not fit the model or run it is loaded into."""


class BagError(CaveatError, ValueError):
    """A ROS 2 bag cannot be replayed: damaged (metadata or storage), or a recording that never closed."""


class ObservationError(CaveatError, ValueError):
    """An observation handed to a planner is malformed (missing key, wrong shape or dtype, NaN, absurd value)."""


class ActionError(CaveatError, ValueError):
    """An action handed to the environment is malformed (wrong shape, NaN or inf)."""


class PlanError(CaveatError, FloatingPointError):
    """The policy produced a non-finite plan (``inference.on_invalid_plan=error``)."""


class TrainingDivergedError(CaveatError, FloatingPointError):
    """The training loss became NaN or inf (learning rate too high, or broken demonstrations)."""


class OutputError(CaveatError, OSError):
    """An output cannot be written where the user pointed it (no permission, not a folder, a full disk)."""


class LockedError(CaveatError, RuntimeError):
    """Another process is writing the same output (e.g. two collections into one ``out``)."""


def full_error() -> bool:
    """``HYDRA_FULL_ERROR=1``: show tracebacks of user errors too (Hydra's own switch)."""
    return os.environ.get("HYDRA_FULL_ERROR", "") not in ("", "0")


def user_errors(main: Callable[..., Any]) -> Callable[..., Any]:
    """Wrap an entry point: a :class:`CaveatError` prints ``error: <message>`` to stderr and exits with
    status 2, without a traceback (unless ``HYDRA_FULL_ERROR=1``). Put it below ``@hydra.main``."""

    @functools.wraps(main)
    def wrapped(*args, **kwargs):
        try:
            return main(*args, **kwargs)
        except CaveatError as e:
            if full_error():
                raise
            print(f"error: {e}", file=sys.stderr)
            sys.exit(2)

    return wrapped


def require(condition: bool, message: str) -> None:
    """Raise :class:`ConfigError` with ``message`` unless ``condition``: the schemas' checks
    (``__post_init__``) read as the rule they state."""
    if not condition:
        raise ConfigError(message)
