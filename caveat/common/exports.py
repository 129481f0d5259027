"""Lazy public names for a package's ``__init__`` (PEP 562): ``from caveat.inference import
RecedingHorizonPlanner`` imports the module that defines it on first use, so that importing a package,
or one light module inside it (a ``configuration``, the ``--help`` of an entry point), does not import
torch, MuJoCo or numba."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_exports(package: str, modules: dict[str, tuple[str, ...]]
                 ) -> tuple[list[str], Callable[[str], object], Callable[[], list[str]]]:
    """``(__all__, __getattr__, __dir__)`` for ``package``, whose ``modules`` maps each submodule
    (relative to the package) to the public names it defines."""
    exports = {name: module for module, names in modules.items() for name in names}

    def __getattr__(name: str) -> object:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{exports[name]}"), name)
        globals_of_package = importlib.import_module(package).__dict__
        globals_of_package[name] = value  # the next access is a plain attribute
        return value

    def __dir__() -> list[str]:
        return sorted(set(importlib.import_module(package).__dict__) | set(exports))

    return sorted(exports), __getattr__, __dir__
