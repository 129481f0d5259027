import subprocess
import sys

import numpy as np
import pytest
import trimesh
from hydra import compose, initialize_config_dir
from PIL import Image

from caveat.config import CONFIG_DIR, register_configs
from caveat.sim.tools import load_tool_config


def tool_config(*overrides):
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return load_tool_config(compose(config_name="scene", overrides=list(overrides)))


def test_render_writes_a_top_down_png(tmp_path):
    from caveat.sim.render import render_scene

    out = tmp_path / "scene.png"
    summary = render_scene(tool_config("env=two_rooms", "seed=2"), str(out))
    img = np.asarray(Image.open(out))
    assert img.ndim == 3 and img.shape[0] > 200 and img.std() > 10
    assert summary["family"] == "two_rooms" and summary["reference_voxels"] > 1000


def test_export_writes_a_mesh_matching_the_scene(tmp_path):
    from caveat.sim.export import export_scene
    from caveat.sim.tools import tool_scene

    c = tool_config("env=complex_topology", "seed=1")
    path = export_scene(c, str(tmp_path / "scene.stl"))
    mesh = trimesh.load(path)
    lo, hi = tool_scene(c).bounds
    assert len(mesh.faces) > 100
    assert np.all(mesh.bounds[0] <= lo + 1e-6) and np.all(mesh.bounds[1] >= hi - 1e-6)


def test_watch_saves_frames_without_a_display(tmp_path, monkeypatch):
    from caveat.sim.watch import watch

    monkeypatch.delenv("DISPLAY", raising=False)
    out = watch(tool_config("env=two_rooms", "seed=1", "steps=3", f"out={tmp_path}"))
    assert sorted(p.name for p in out.glob("camera_*.png")) == ["camera_0001.png", "camera_0002.png",
                                                                 "camera_0003.png"]
    assert (out / "topdown.png").stat().st_size > 1000


@pytest.mark.slow
def test_demo_runs_the_whole_pipeline_and_reports(tmp_path, capsys):
    from caveat.demo import run_demo

    room = ["+env.params.length=[6.0,6.5]", "+env.params.width=[4.0,4.5]"]
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose(config_name="demo", overrides=[
            "env=two_rooms", *room, "env.max_steps=30", "dataset=none", "episodes=2", f"out_dir={tmp_path}",
            "sensors.os2.columns=256", "sensors.os2.num_points=128", "progress=false", "train_preset=quick",
            "eval_env=two_rooms", "layouts=1", "starts=1", "workers=1",  # pools: the end-to-end tests
            "eval_args=[" + ",".join(f'"{a}"' for a in [*room, "max_steps=5", "trial_plots=1"]) + "]"])
    result = run_demo(load_tool_config(cfg))
    rows = {r["explorer"]: r for r in result["rows"]}
    assert set(rows) == {"fuel", "nearest_frontier"}
    assert rows["fuel"]["collisions"] == 0 and rows["fuel"]["coverage_pct"] > 50
    for name in ("topdown.png", "coverage_vs_distance.png", "camera_frames.png", "demos/two_rooms.h5",
                 "eval/summary.json", "eval/summary.md", "eval/coverage_vs_distance.png",
                 "pretrained/summary.json", "pretrained/coverage_vs_distance.png"):
        assert (tmp_path / name).is_file(), name
    assert result["run"].startswith(str(tmp_path / "runs"))
    variants = result["summary"]["variants"]
    assert set(variants) == {"caveat", "expert", "random_walk"}
    assert all(v["collisions"] == 0 for v in variants.values())
    assert result["summary"]["checkpoint"].startswith(result["run"])
    # the pretrained stage flew the shipped policy, with its own sensors, on the same trials
    from caveat.train.sources import policy_folder

    shipped = result["pretrained_summary"]
    assert shipped["checkpoint"] == str(policy_folder("caveat-small"))
    assert set(shipped["variants"]) == {"caveat", "expert", "random_walk"}
    assert all(v["collisions"] == 0 for v in shipped["variants"].values())
    assert [t["start"] for t in shipped["variants"]["caveat"]["per_trial"]] == \
        [t["start"] for t in variants["caveat"]["per_trial"]]
    out = capsys.readouterr().out
    assert "Trajectory statistic" in out and "nearest_frontier" in out and "| random_walk |" in out
    assert f"plot: {tmp_path / 'eval' / 'coverage_vs_distance.png'}" in out


def test_demo_refuses_the_protocol_v1_trial_count_with_the_new_keys():
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose(config_name="demo", overrides=["trials=4"])
    with pytest.raises(ValueError, match="use layouts=N starts=M"):
        load_tool_config(cfg)


def test_config_errors_name_the_problem():
    with pytest.raises(Exception, match="vmax"):
        tool_config("flight.vmax=1")
    with pytest.raises(ValueError, match="flight.v_max must be positive"):
        tool_config("flight.v_max=-1")
    with pytest.raises(Exception, match="columns"):
        tool_config("sensors.os2.columns=abc")


def test_entry_point_runs_and_fails_loudly(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "caveat.sim.render", "env=four_rooms", "seed=1",
                         f"out={tmp_path / 'x.png'}"], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "x.png").is_file() and "reference_voxels" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "caveat.sim.render", "env=five_rooms"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "five_rooms" in bad.stderr
