"""Lazy public names for a package's ``__init__`` (PEP 562): ``from caveat.inference import
RecedingHorizonPlanner`` imports the module that defines it on first use, so that importing a package,
or one light module inside it (a ``configuration``, the ``--help`` of an entry point), does not import
torch, MuJoCo or numba."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_exports(package: str, exports: dict[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` whose public names ``exports`` maps to the submodule
    (relative to the package) that defines each."""

    def __getattr__(name: str) -> object:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{exports[name]}"), name)
        globals_of_package = importlib.import_module(package).__dict__
        globals_of_package[name] = value  # the next access is a plain attribute
        return value

    def __dir__() -> list[str]:
        return sorted(set(importlib.import_module(package).__dict__) | set(exports))

    return __getattr__, __dir__
