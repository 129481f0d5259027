"""One command-line convention (docs/architecture.md, "Command lines"): every Hydra entry point answers
``--help`` from configs/ without starting Hydra (caveat.config.help.quick_help), naming its config; the tools
that take files parse their arguments with argparse, exit 0 on ``--help`` and 2 with one error line on
a bad argument, and print what they printed before the change (tests/fixtures/cli_outputs.json, written
by the hand-parsing code on the inputs of :func:`folders`)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from caveat.config import help as cli
from caveat.deploy import replay
from caveat.errors import ConfigError
from caveat.eval import paths, report
from caveat.sim import textures

ROOT = Path(__file__).resolve().parents[1]
BEFORE = json.loads((ROOT / "tests" / "fixtures" / "cli_outputs.json").read_text())
def hydra_entry_points() -> dict[str, tuple[str, Path]]:
    """Every module under caveat/ with a ``@hydra.main``: its ``python -m`` name -> its config name, its file."""
    out = {}
    for f in sorted((ROOT / "caveat").rglob("*.py")):
        m = re.search(r'@hydra\.main\([^)]*config_name="(\w+)"', f.read_text())
        if m:
            parts = f.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__main__" else parts)] = m.group(1), f
    return out


ENTRY_POINTS = hydra_entry_points()


def run(*args: str, cwd=ROOT) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "egl"}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_the_entry_points_are_found_and_use_the_quick_help():
    assert {"caveat.eval", "caveat.train", "caveat.expert.collect", "caveat.demo", "caveat.sim.render",
            "caveat.deploy.ros2", "caveat.deploy.sim_bridge"} <= set(ENTRY_POINTS)
    missing = {m for m, (_, f) in ENTRY_POINTS.items() if "@quick_help(" not in f.read_text()}
    assert not missing, f"Hydra entry points without @quick_help: {sorted(missing)}"


@pytest.mark.parametrize("module", sorted(ENTRY_POINTS))
def test_every_hydra_entry_point_answers_help_naming_its_config(module):
    out = run("-m", module, "--help")
    assert out.returncode == 0, out.stderr[-2000:]
    text = out.stdout
    assert f"config: configs/{ENTRY_POINTS[module][0]}.yaml" in text, text
    assert f"usage: python -m {module} " in text and f"example: python -m {module} " in text
    assert "config groups" in text and "--cfg job" in text and "is powered by Hydra" not in text


def test_the_help_lists_the_config_groups_and_defaults():
    text = cli.help_text("python -m caveat.eval", "eval", "``python -m caveat.eval``: evaluate.", "trials=4")
    assert text.startswith("python -m caveat.eval: evaluate.\n")
    groups = dict(ln.strip().split(": ", 1) for ln in text.splitlines() if re.match(r"  \w+: ", ln))
    assert "none*" in groups["ablation"].split(", ") and "fuel*" in groups["expert"]  # the defaults list's picks
    assert groups["task_eval"].endswith("(default: the one task names)")
    assert "model" not in groups and "train" not in groups  # groups the evaluation config has no key for
    options = sorted(p.stem for p in (ROOT / "configs" / "ablation").glob("*.yaml"))
    assert [o.rstrip("*") for o in groups["ablation"].split(", ")] == options
    assert "config groups: none" in cli.help_text("python -m caveat.deploy.ros2", "ros2", None, "seed=1")


def test_quick_help_answers_only_a_call_that_asks_for_help(monkeypatch, capsys):
    calls = []
    wrapped = cli.quick_help("eval", example="trials=4")(lambda *a: calls.append(a))
    for argv, asked in ((["env=two_rooms", "--help"], True), (["-h"], True), (["out_dir=-h"], False),
                        (["--hydra-help"], False), ([], False)):
        monkeypatch.setattr(sys, "argv", ["prog", *argv])
        calls.clear()
        wrapped()
        assert (not calls) == asked, argv
        assert ("config: configs/eval.yaml" in capsys.readouterr().out) == asked
    calls.clear()
    wrapped("cfg")  # called with a config (as from code): never the help
    assert calls == [("cfg",)]


# -- the argparse tools ------------------------------------------------------------------------------
def trial(i, cov, start=(0, 0, 1, 0)):
    return {"index": i, "seed": i, "layout": 0, "start_index": i, "scene_seed": 0, "start": list(start),
            "distance": [0.0, 2.0, 4.0], "coverage": [0.0, cov, cov], "collisions": 0, "fallbacks": i,
            "steps": 2, "reason": "step_cap", "plan_ms_mean": 1.0, "plan_ms_median": 1.0}


def path_trial(i, xs, cov):
    xs = np.asarray(xs, float)
    poses = np.stack([xs, np.zeros_like(xs), np.ones_like(xs), np.zeros_like(xs)], 1)
    d = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(xs)))])
    return {"index": i, "seed": i, "layout": 0, "start_index": i, "scene_seed": 0, "start": [0, 0, 1, 0],
            "distance": d.tolist(), "coverage": list(cov), "poses": poses.tolist(), "collisions": 0,
            "fallbacks": 0, "steps": len(xs) - 1, "reason": "step_cap", "plan_ms_mean": 1.0, "plan_ms_median": 1.0}


def write(root: Path, name: str, variants: dict, *, max_distance=4.0) -> None:
    (root / name).mkdir()
    s = report.summarize(variants, max_distance, 1.0, max_distance)
    (root / name / "summary.json").write_text(json.dumps({**s, "env": "complex_topology_test", "seed": 0}))


def folders(root: Path) -> None:
    """a, b and e fly trials 0-2 from one start, c and d trials 0-1 from another; ev holds poses."""
    for name, covs, start in [("a", [80.0, 90.0, 70.0], (0, 0, 1, 0)), ("b", [40.0, 95.0, 60.0], (0, 0, 1, 0)),
                              ("e", [60.0, 70.0, 90.0], (0, 0, 1, 0)), ("c", [10.0, 20.0], (2, 2, 1, 0)),
                              ("d", [30.0, 10.0], (2, 2, 1, 0))]:
        write(root, name, {"caveat": [trial(i, c, start) for i, c in enumerate(covs)],
                           "other": [trial(i, c - 5, start) for i, c in enumerate(covs)]})
    back = np.concatenate([np.arange(0, 10.01, 0.5), np.arange(9.5, -0.01, -0.5)])
    straight, cov = np.arange(0, 20.01, 0.5), np.linspace(0, 80, 41)
    write(root, "ev", {"straight": [path_trial(i, straight + 0.0001 * i, cov) for i in range(3)],
                       "back": [path_trial(i, back, cov * 0.5) for i in range(3)]}, max_distance=40.0)


def test_the_tools_print_what_they_printed_before(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    folders(tmp_path)
    for command, before in BEFORE.items():
        tool, *args = command.split()
        if "--pair" in args:  # captured before the cluster bootstrap became --pair's default
            args += ["--ci", "trials"]
        assert {"report": report, "paths": paths}[tool].main(args) == 0
        assert capsys.readouterr().out == before, command
    monkeypatch.chdir(tmp_path / "a")
    assert report.main([]) == 0  # no folder: the current one
    assert capsys.readouterr().out == "rewrote ./summary.md and its figures\n"
    textures.main([str(tmp_path / "tex")])
    assert capsys.readouterr().out == f"wrote 10 textures to {tmp_path / 'tex'}\n"
    assert sorted(p.name for p in (tmp_path / "tex").iterdir()) == sorted(f"{m}.png" for m in textures.MATERIALS)


TOOLS = {"caveat.eval.report": report.main, "caveat.eval.paths": paths.main, "caveat.sim.textures": textures.main,
         "caveat.deploy.replay": replay.main}
BAD = {"caveat.eval.report": (["--pair", "a"], "argument --pair: expected 2 arguments"),
       "caveat.eval.paths": (["a", "--upto", "far"], "argument --upto: invalid float value: 'far'"),
       "caveat.sim.textures": (["a", "b"], "unrecognized arguments: b"),
       "caveat.deploy.replay": (["bag", "polcy=x"], "unknown key(s) polcy")}


@pytest.mark.parametrize("name", TOOLS)
def test_each_tool_answers_help_and_refuses_a_bad_argument_in_one_line(name, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing is written where the tests run
    with pytest.raises(SystemExit) as e:
        TOOLS[name](["--help"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith(f"usage: python -m {name} ")
    args, message = BAD[name]
    with pytest.raises(SystemExit) as e:
        TOOLS[name](args)
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if "error: " in ln]
    assert e.value.code == 2 and len(errors) == 1 and message in errors[0] and "Traceback" not in err, err
    assert not list(tmp_path.iterdir())


def test_replay_settings_are_typed_and_checked():
    s = replay.settings(["seed=3", "period=0.5", "topics.points=/ouster/points", "out=x=y"])
    assert s == {"seed": 3, "period": 0.5, "topics.points": "/ouster/points", "out": "x=y"}
    for bad, message in ((["seed=1.5"], "seed takes an integer, got '1.5'"),
                         (["period=fast"], "period takes a number"), (["seed"], "'seed': expected KEY=VALUE"),
                         (["topic.points=/p"], "unknown key(s) topic.points")):
        with pytest.raises(ConfigError, match=re.escape(message)):
            replay.settings(bad)
