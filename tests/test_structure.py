"""The package's shape: no import circles, imports that respect the layer order of
docs/architecture.md (those inside functions included), and no unreachable statements."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "caveat"

# docs/architecture.md, "Layers": a module may import from its own layer and the layers before it
LAYERS = [
    ["errors"],
    ["common"],
    ["config"],
    ["geometry"],
    ["sim"],
    ["data"],
    ["expert"],
    ["models"],
    ["train"],
    ["inference"],
    ["eval"],
    ["demo", "bench", "dagger", "deploy", "viz"],
]
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def modules() -> dict[str, Path]:
    out = {}
    for f in PACKAGE.rglob("*.py"):
        parts = f.relative_to(PACKAGE.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def imports(path: Path, mods: dict[str, Path]) -> set[str]:
    """The caveat modules ``path`` imports, at module level or inside functions."""

    def resolve(name: str) -> str | None:
        parts = name.split(".")
        for i in range(len(parts), 0, -1):
            if ".".join(parts[:i]) in mods:
                return ".".join(parts[:i])
        return None

    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {resolve(a.name) for a in node.names if a.name.startswith("caveat")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("caveat"):
            out |= {resolve(f"{node.module}.{a.name}") or resolve(node.module) for a in node.names}
    return {m for m in out if m}


def graph() -> dict[str, set[str]]:
    mods = modules()
    return {m: imports(f, mods) - {m} for m, f in mods.items()}


def layer(module: str) -> str:
    """A module's layer: its package's; each package's ``configuration`` module (its schemas, beside its
    code) sits in the config layer, which composes them."""
    parts = module.split(".")
    if parts[-1] == "configuration":
        return "config"
    return parts[1] if len(parts) > 1 else "errors"  # the package's __init__ sits at the bottom


def test_every_package_has_a_layer():
    assert {layer(m) for m in graph()} <= set(RANK), sorted({layer(m) for m in graph()} - set(RANK))


def test_imports_respect_the_layer_order():
    bad = [f"{a} -> {b}" for a, bs in graph().items() for b in bs
           if layer(b) != "errors" and RANK[layer(b)] > RANK[layer(a)] and a != "caveat"]
    assert not bad, "imports against the layer order of docs/architecture.md:\n" + "\n".join(sorted(bad))


def test_schemas_beside_their_code_import_only_schemas():
    """Every ``caveat/<package>/configuration.py`` imports nothing of caveat but errors, common and other
    schemas, and nothing heavy (so composing a config never imports torch, MuJoCo or numba)."""
    mods = modules()
    schema_mods = [m for m in mods if m.endswith(".configuration")]
    assert {"caveat.sim.configuration", "caveat.inference.configuration", "caveat.models.configuration"} <= set(
        schema_mods)
    for m in schema_mods:
        bad = {d for d in imports(mods[m], mods)
               if not (d.endswith(".configuration") or layer(d) in ("errors", "common"))}
        assert not bad, f"{m} imports {sorted(bad)}"
        heavy = {"torch", "mujoco", "numba", "numpy"} & set(third_party_imports_of(mods[m]))
        assert not heavy, f"{m} imports {sorted(heavy)}"


def third_party_imports_of(path: Path) -> list[str]:
    """Top-level names of every absolute import in ``path``."""
    tree = ast.parse(path.read_text())
    return ([a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
            + [n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
               and n.level == 0])


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of ``g``: its strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    return found


def test_no_import_circles():
    assert not cycles(graph()), f"import circles: {cycles(graph())}"


def test_the_checks_catch_what_they_look_for(tmp_path):
    code = "def f():\n    return 1\n    x = 2\n"
    assert unreachable(ast.parse(code), "m.py") == ["m.py:3"]
    assert layer("caveat.sim.env") == "sim" and RANK["eval"] > RANK["sim"]
    f = tmp_path / "m.py"  # an import inside a function is seen
    f.write_text("def g():\n    from caveat.eval.run import evaluate\n    import caveat.sim.env\n")
    assert imports(f, modules()) == {"caveat.eval.run", "caveat.sim.env"}
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_task_table_targets_resolve_to_the_layers_that_may_hold_them():
    from caveat.common.tasks import TASKS, resolve
    from caveat.eval.evaluations import EvalTask

    for t in TASKS.values():
        assert isinstance(resolve(t.evaluation), EvalTask) and layer(t.evaluation.split(":")[0]) == "eval"
        if t.start:
            assert callable(resolve(t.start)) and layer(t.start.split(":")[0]) == "sim"


def unreachable(tree: ast.AST, where: str) -> list[str]:
    out = []
    for node in ast.walk(tree):
        for field in ("body", "orelse", "finalbody"):
            block = getattr(node, field, None)
            if not isinstance(block, list):
                continue
            for stmt, nxt in zip(block, block[1:], strict=False):
                if isinstance(stmt, ast.Return | ast.Raise | ast.Continue | ast.Break):
                    out.append(f"{where}:{nxt.lineno}")
    return out


def test_no_unreachable_statements():
    bad = [hit for f in sorted(PACKAGE.rglob("*.py")) for hit in unreachable(ast.parse(f.read_text()), str(f))]
    assert not bad, "statements after return/raise/continue/break:\n" + "\n".join(bad)


# -- every third-party import is a declared dependency ---------------------------------------------
# installed by `make test` outside pyproject.toml (its declared dependencies would pull a CUDA torch)
UNDECLARED_BY_DESIGN = {"robomimic": "Makefile: pip install --no-deps robomimic==0.3.0 (tests/data only)",
                        "lerobot": "scripts/check_lerobot_export.py runs in LeRobot's own venv (docs/data.md)"}


def _requirement_name(req: str) -> str:
    import re

    return re.split(r"[\s\[<>=!~;]", req, maxsplit=1)[0].lower().replace("_", "-")


def declared() -> set[str]:
    import tomllib

    project = tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"]) + [r for extra in project["optional-dependencies"].values() for r in extra]
    return {_requirement_name(r) for r in reqs}


def third_party_imports(folder: Path) -> dict[str, str]:
    """Top-level names of the absolute imports in ``folder`` that are neither stdlib nor this checkout's
    own (caveat, tests, scripts), at module level or inside functions, with one file that imports each."""
    import sys

    own = {"caveat", "tests", "scripts"}
    out = {}
    for f in sorted(folder.rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module
                     else [])
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top not in own:
                    out.setdefault(top, str(f.relative_to(PACKAGE.parent)))
    return out


def test_every_third_party_import_is_declared_in_pyproject():
    """caveat/, scripts/, tests/ and the studies' analyses (docs/studies/) import only what pyproject.toml
    declares (its dependencies or an extra), by the distribution that provides the module
    (importlib.metadata), not by a guess at names.
    Mutation caught: safetensors dropped from the dependencies (it came only through diffusers)."""
    from importlib.metadata import packages_distributions

    provides = packages_distributions()
    names = declared()
    missing = {}
    for folder in ("caveat", "scripts", "tests", "docs/studies"):
        for top, where in third_party_imports(PACKAGE.parent / folder).items():
            if top in UNDECLARED_BY_DESIGN:
                continue
            dists = {d.lower().replace("_", "-") for d in provides.get(top, [])}
            if not dists & names:
                missing[top] = f"{where} (provided by {sorted(dists) or 'nothing installed'})"
    assert not missing, f"imports not declared in pyproject.toml: {missing}"
    assert "safetensors" in names and "pytest-timeout" in names


def test_importing_a_package_or_the_configs_imports_no_torch_mujoco_or_numba():
    """The packages export their names lazily (caveat/common/exports.py) and the schemas import nothing
    heavy, so `import caveat.inference`, composing a config or an entry point's --help stays light.
    Mutation caught: an eager `from caveat.inference.receding_horizon import ...` in a package __init__."""
    import subprocess
    import sys

    code = ("import sys, caveat, caveat.inference, caveat.models, caveat.train, caveat.expert, caveat.sim, "
            "caveat.geometry, caveat.config as c; c.compose(c.EvalConfig); "
            "heavy = sorted(m for m in ('torch', 'mujoco', 'numba') if m in sys.modules); print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={"PYTHONPATH": str(PACKAGE.parent), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"
    import caveat.inference as inference

    assert "RecedingHorizonPlanner" in dir(inference) and "RecedingHorizonPlanner" in inference.__all__
    try:
        inference.NoSuchName  # noqa: B018
    except AttributeError as e:
        assert "caveat.inference" in str(e) and "NoSuchName" in str(e)
    else:
        raise AssertionError("an unknown name must raise AttributeError")
