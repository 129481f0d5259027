"""Command lines (docs/architecture.md, "Command lines"): a quick ``--help`` for the Hydra entry points.

The pipeline's entry points (``python -m caveat.eval``, ``caveat.train``, ``caveat.expert.collect``, ...)
are Hydra apps that take ``key=value`` overrides; tools that take files (``caveat.eval.report``,
``caveat.deploy.replay``, ...) use argparse. Hydra's own ``--help`` lists the config groups by copying
its whole config repository for every group it looks into, 6-8 s (docs/benchmarks.md). :func:`quick_help`
answers ``--help`` / ``-h`` before Hydra starts, from ``configs/`` (the entry point's docstring, its
config file and that file's usage comment, the config groups it has and their options, an example), in
a few milliseconds beyond importing the entry module; everything else, ``--hydra-help`` and ``--cfg job``
included, is Hydra's.
"""

from __future__ import annotations

import functools
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

HELP_FLAGS = ("--help", "-h")


def asks_for_help(argv: list[str]) -> bool:
    """Whether a Hydra command line asks for the app's help (``--help`` or ``-h`` anywhere, as Hydra reads it)."""
    return any(a in HELP_FLAGS for a in argv)


def quick_help(config_name: str, example: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator for a Hydra entry point, put above ``@hydra.main``: called without arguments on a command
    line that asks for help, it prints :func:`help_text` (``example``: one command line's overrides) and
    returns without starting Hydra; any other call goes to Hydra unchanged."""

    def wrap(main: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(main)
        def wrapped(*args: Any, **kwargs: Any) -> Any:
            if not args and not kwargs and asks_for_help(sys.argv[1:]):
                module = sys.modules.get(main.__module__)
                print(help_text(program(module), config_name, getattr(module, "__doc__", None), example))
                return None
            return main(*args, **kwargs)

        return wrapped

    return wrap


def program(module: Any) -> str:
    """``python -m <module>`` for an entry module (``caveat.eval`` for ``caveat/eval/__main__.py``)."""
    spec = getattr(module, "__spec__", None)
    name = spec.name if spec is not None else getattr(module, "__name__", "caveat")
    return f"python -m {name.removesuffix('.__main__')}"


def _plain(text: str) -> str:
    """Docstring markup as plain text: ``x`` and :role:`x` become x."""
    return re.sub(r":\w+:`([^`]*)`", r"\1", text).replace("``", "")


def config_groups(config_dir: Path) -> dict[str, list[str]]:
    """Every config group under ``config_dir`` (a folder of ``*.yaml`` options, nested ones as ``a/b``) and
    its options, sorted: what ``group=option`` can name."""
    groups: dict[str, list[str]] = {}
    for f in sorted(config_dir.rglob("*.yaml")):
        if f.parent != config_dir:
            groups.setdefault(f.parent.relative_to(config_dir).as_posix(), []).append(f.stem)
    return groups


def config_defaults(config_file: Path) -> tuple[list[str], dict[str, str]]:
    """A config's ``defaults`` list: the schemas it names (``eval_schema``; ``_self_`` left out) and the
    option it picks of each group (``group: option``; Hydra's own groups left out)."""
    import yaml

    schemas, picks = [], {}
    for entry in yaml.safe_load(config_file.read_text()).get("defaults", []):
        if isinstance(entry, str):
            schemas += [] if entry == "_self_" else [entry]
            continue
        for key, value in entry.items():
            group = key.removeprefix("optional ").removeprefix("override ").strip().lstrip("/").split("@")[0]
            if not group.startswith("hydra"):
                picks[group] = str(value)
    return schemas, picks


def schema_keys(schemas: list[str]) -> set[str] | None:
    """The top-level keys of the schemas registered in Hydra's ConfigStore under these names (registered
    first where they are not yet; None: no such schema), read from the stored nodes without the copy that
    loading one makes."""
    from hydra.core.config_store import ConfigStore

    from caveat.config import register_configs

    repo = ConfigStore.instance().repo
    if not all(f"{name}.yaml" in repo for name in schemas):
        register_configs()
    nodes = [repo.get(f"{name}.yaml") for name in schemas]
    if not nodes or any(n is None or not hasattr(n, "node") for n in nodes):
        return None
    return {str(k) for n in nodes for k in n.node}


def help_text(prog: str, config_name: str, doc: str | None, example: str) -> str:
    """The help page of entry point ``prog`` whose config is ``configs/<config_name>.yaml``."""
    import textwrap

    from caveat.config import CONFIG_DIR

    config_dir = Path(CONFIG_DIR)
    config = config_dir / f"{config_name}.yaml"
    lines = [_plain(doc.strip().split("\n\n")[0]) if doc else prog, ""]
    lines += [f"usage: {prog} [GROUP=OPTION ...] [KEY=VALUE ...]  (Hydra overrides; -m: a sweep over a,b,c)", ""]
    lines += [f"config: configs/{config.name}"]
    lines += ["  " + ln[1:].removeprefix(" ") for ln in config.read_text().splitlines() if ln.startswith("#")]
    schemas, defaults = config_defaults(config)
    keys = schema_keys(schemas)
    groups = {g: o for g, o in config_groups(config_dir).items() if keys is None or g in defaults or g in keys}
    lines += ["", "config groups (GROUP=OPTION; * the default):" if groups else "config groups: none"]
    for group, options in groups.items():
        chosen = defaults.get(group, "")
        text = ", ".join(o + "*" if o == chosen else o for o in options)
        if chosen.startswith("${"):  # an interpolation: the option another group's choice names
            text += f" (default: the one {chosen[2:-1]} names)"
        lines.append(textwrap.fill(text, 116, initial_indent=f"  {group}: ", subsequent_indent="      "))
    lines += ["", f"example: {prog} {example}",
              f"every key and its value: {prog} --cfg job [overrides]; Hydra's own flags: {prog} --hydra-help"]
    return "\n".join(lines)
