"""The probes of issue 41, part A (docs/reliability.md, "Probes"): each test is the probe as it was run,
on tiny inputs. Before the fixes each of them lost data, gave a silently wrong result or ended in a
traceback; now each is refused with one line, ``error: ...``, exit status 2 (or the error type that
prints it), and leaves every file as it was."""

import json
import math
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from caveat.data.format import check_file
from caveat.errors import CaveatError, CheckpointError, ConfigError
from caveat.expert import collect as C
from caveat.train.sources import load_policy
from tests.expert.test_collect import tiny
from tests.reliability.test_regressions import assert_user_error, cli
from tests.train.fixtures import write_synthetic


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """A real two-room demonstration (one 12-step episode): its scene can be regenerated for viewing."""
    out = tmp_path_factory.mktemp("probe_demo") / "two_rooms.h5"
    C.collect(tiny(episodes=1, seed=3, out=str(out)))
    return out


def refused(main, argv: list[str], capsys, *needles: str) -> str:
    """``main(argv)`` of an argparse entry point is a user error: one ``error: ...`` line, exit status 2
    (an exception escaping instead is the traceback the probe saw)."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for n in needles:
        assert n in err, (n, err)
    return err


# -- 1 and 4. python -m caveat.viz --------------------------------------------------------------------
def test_viz_never_overwrites_its_input_or_a_file_it_did_not_write(demo, tmp_path, capsys):
    pytest.importorskip("rerun")
    from caveat.viz.__main__ import main

    a = tmp_path / "a.h5"
    shutil.copy(demo, a)
    before = a.read_bytes()
    refused(main, [str(a), "--out", str(a)], capsys, "is the demo file itself")  # was: exit 0, demo file lost
    assert a.read_bytes() == before and check_file(a)
    other = write_synthetic(tmp_path / "four_rooms.h5", lengths=(5,))  # another demo file
    kept = other.read_bytes()
    refused(main, [str(a), "--out", str(other)], capsys, f"{other} exists and is not a recording caveat wrote")
    assert other.read_bytes() == kept
    notes = tmp_path / "notes.rrd"  # an .rrd name does not make a file caveat's
    notes.write_text("my notes")
    refused(main, [str(a), "--out", str(notes)], capsys, "never overwritten")
    assert notes.read_text() == "my notes"
    rrd = tmp_path / "ep.rrd"
    for _ in range(2):  # a recording caveat wrote is replaced by the next one
        assert main([str(a), "--out", str(rrd)]) == 0
        assert rrd.read_bytes().startswith(b"RRF")
    capsys.readouterr()


def test_viz_into_an_unwritable_place_is_one_line(demo, tmp_path, capsys):
    pytest.importorskip("rerun")
    from caveat.viz.__main__ import main

    # a file where its folder should be (was: a FileExistsError traceback)
    refused(main, [str(demo), "--out", str(demo / "ep.rrd")], capsys, f"--out {demo} cannot be written")
    if Path("/proc/self").is_dir():  # a folder that takes no file (was: Rerun's RuntimeError traceback)
        refused(main, [str(demo), "--out", "/proc/caveat-probe.rrd"], capsys, "--out /proc cannot be written")
    refused(main, [str(demo), "--out", str(tmp_path)], capsys, "is a folder")
    assert list(tmp_path.iterdir()) == []


# -- 2. python -m caveat.data.export ------------------------------------------------------------------
def test_robomimic_export_never_replaces_a_file_and_leaves_no_temp_file(demo, tmp_path, capsys, monkeypatch):
    from caveat.data import export
    from caveat.data.export import main

    other = write_synthetic(tmp_path / "four_rooms.h5", lengths=(5,))  # another demo file
    kept = other.read_bytes()
    refused(main, ["robomimic", str(demo), str(other)], capsys, f"{other} exists", "never replaces")
    assert other.read_bytes() == kept  # was: silently replaced by the export of two_rooms.h5
    folder = tmp_path / "out"
    folder.mkdir()
    refused(main, ["robomimic", str(demo), str(folder)], capsys, f"{folder} is a folder")  # was: IsADirectoryError
    assert sorted(p.name for p in tmp_path.iterdir()) == ["four_rooms.h5", "out"]  # no out.tmp left behind
    refused(main, ["robomimic", str(demo), str(other / "x.h5")], capsys, f"cannot write {other / 'x.h5'}")

    def broken(path, name):
        raise RuntimeError("the disk died midway")

    monkeypatch.setattr(export, "read_episode", broken)  # a failure once the temporary file is open
    with pytest.raises(RuntimeError, match="midway"):
        export.to_robomimic(demo, tmp_path / "v2.h5")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["four_rooms.h5", "out"]  # no v2.h5, no v2.h5.tmp


def test_lerobot_export_to_an_existing_file_is_one_line(demo, tmp_path, capsys):
    pytest.importorskip("pyarrow")
    pytest.importorskip("pandas")
    from caveat.data.export import main

    other = write_synthetic(tmp_path / "four_rooms.h5", lengths=(5,))
    kept = other.read_bytes()
    # was: a NotADirectoryError traceback
    refused(main, ["lerobot", str(demo), str(other)], capsys, f"{other} exists and is a file")
    assert other.read_bytes() == kept


# -- 3. a mesh of degenerate triangles ----------------------------------------------------------------
def test_a_mesh_whose_triangles_are_all_degenerate_is_refused_naming_the_file(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    from caveat.sim.configuration import MeshEnvConfig
    from caveat.sim.mesh_scene import load_mesh_scene

    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 5, 0], [0, 5, 3], [0, 5, 6.0]])  # collinear triples
    path = tmp_path / "flat.stl"
    trimesh.Trimesh(v, np.array([[0, 1, 2], [3, 4, 5], [0, 0, 3]]), process=False).export(path)
    with pytest.raises(ConfigError, match=f"mesh {path}: all 3 triangles are degenerate"):
        load_mesh_scene(MeshEnvConfig(path=str(path)))
    # the probe: an evaluation of it (was: exit 0 and 47.6 % "coverage" of an empty world)
    out = cli("-m", "caveat.eval", "env=mesh", f"env.mesh.path={path}", "planner=random_walk", "trials=1",
              "max_steps=2", "trial_plots=0", "progress=false", "out_dir=ev", cwd=tmp_path)
    assert_user_error(out, "all 3 triangles are degenerate", str(path))
    assert not (tmp_path / "ev").exists()


# -- 5. smaller ones ----------------------------------------------------------------------------------
def test_gym_make_refuses_an_unknown_family_and_a_non_integer_max_steps():
    import caveat  # noqa: F401  (registers the ids)

    for kwargs in ({"family": "nope"}, {"env": {"family": "nope"}}):  # was: accepted until reset()
        with pytest.raises(ConfigError, match="unknown scene family 'nope'.*four_rooms"):
            gym.make("caveat/Explore-v0", **kwargs)
    for bad in (math.nan, math.inf):  # was: a plain ValueError (cannot convert float NaN to integer)
        with pytest.raises(ConfigError, match="env.max_steps"):
            gym.make("caveat/Explore-v0", family="two_rooms", max_steps=bad)
    env = gym.make("caveat/Explore-v0", family="two_rooms", max_steps=12.0)  # an integral float stays fine
    assert env.unwrapped.cfg.env.max_steps == 12 and env.unwrapped.cfg.env.family == "two_rooms"


def test_a_foreign_pt_file_is_not_a_caveat_checkpoint_and_weights_only_false_is_never_advised(tmp_path):
    files = {"arrays.pt": {"weights": np.zeros(3)}, "module.pt": torch.nn.Linear(2, 2)}
    for name, obj in files.items():
        torch.save(obj, tmp_path / name)
    (tmp_path / "noise.pt").write_bytes(np.random.default_rng(0).bytes(300))
    for name in [*files, "noise.pt"]:
        with pytest.raises(CheckpointError) as e:
            load_policy(tmp_path / name)
        msg = str(e.value)
        assert f"{tmp_path / name} is not a caveat checkpoint" in msg, msg
        assert "weights_only" not in msg and "\n" not in msg, msg  # was: torch's advice to load it as code


def test_a_sweep_with_failed_jobs_exits_2_naming_them(tmp_path):
    out = cli("-m", "caveat.eval", "-m", "planner=random_walk", "env=two_rooms", "max_steps=2", "trials=1,0",
              "trial_plots=0", "progress=false", "hydra.sweep.dir=sw", "sensors.os2.columns=256", cwd=tmp_path)
    assert out.returncode == 2, out.stderr[-3000:]  # was: 0
    assert "Traceback" not in out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("error: 1 of 2 sweep jobs failed: job 1 (trials=0): trials must be positive"), last
    rows = json.loads((tmp_path / "sw" / "sweep_summary.json").read_text())  # the summary is still written
    assert [r["job"] for r in rows] == [0, 1] and rows[0]["trials"] == 1 and "error" in rows[1]


def test_dagger_checks_the_policy_loads_before_making_its_round_folder(tmp_path):
    from omegaconf import OmegaConf

    from caveat.config import DaggerConfig
    from caveat.dagger.rounds import run_dagger

    base = write_synthetic(tmp_path / "base.h5", lengths=(5,))
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": np.zeros(3)}, foreign)
    for policy, needle in ((tmp_path / "nowhere", "no policy"), (foreign, "is not a caveat checkpoint")):
        c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(DaggerConfig), {
            "env": {"family": "two_rooms", "max_steps": 4}, "progress": False, "policy": str(policy), "rounds": 1,
            "dataset": {"name": "tiny", "families": {"two_rooms": 1}}, "base_data": [str(base)],
            "out": str(tmp_path / "dagger"), "runs_dir": str(tmp_path / "druns")}))
        with pytest.raises(CaveatError, match=needle):
            run_dagger(c)
        assert not (tmp_path / "dagger").exists() and not (tmp_path / "druns").exists()  # was: an empty round_0/
