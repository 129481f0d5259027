"""One regression test per failure a hostile-but-realistic user found (docs/reliability.md, items 1-8),
as close to the user's repro command as a tiny test allows."""

import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from caveat.common.runtime import exclusive_lock
from caveat.config import PlannerConfig, compose, sim_config
from caveat.data.dataset import find_demo_files
from caveat.errors import (
    CheckpointError,
    ConfigError,
    DataNotFoundError,
    LockedError,
    ObservationError,
    PlanError,
)
from caveat.expert import collect as C
from caveat.inference.receding_horizon import RecedingHorizonPlanner
from caveat.inference.sdf import blocked_segments, guide, local_sdf
from caveat.models.policy import DiffusionPolicy
from caveat.sim.env import CaveatEnv
from caveat.train.checkpoint import load_checkpoint
from caveat.train.sources import load_policy
from caveat.train.trainer import latest_run, train
from tests.conftest import ROOT
from tests.expert.test_collect import TINY, tiny
from tests.train.fixtures import tiny_model, tiny_run, train_until_crash, write_synthetic


def cli(*args: str, cwd, env: dict | None = None) -> subprocess.CompletedProcess:
    """``python -m ...`` from ``cwd`` with this checkout importable (the exit status is the caller's)."""
    e = {**os.environ, "PYTHONPATH": str(ROOT)}
    e.pop("HYDRA_FULL_ERROR", None)
    e.update(env or {})
    return subprocess.run([sys.executable, *args], cwd=cwd, env=e, capture_output=True, text=True, timeout=600)


def assert_user_error(out: subprocess.CompletedProcess, *needles: str) -> None:
    """A user error: status 2, one ``error: ...`` message naming the problem, no traceback."""
    assert out.returncode == 2, (out.returncode, out.stderr[-3000:])
    assert "Traceback" not in out.stderr and out.stderr.startswith("error: "), out.stderr[-3000:]
    for n in needles:
        assert n in out.stderr, (n, out.stderr)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("demo") / "synthetic.h5")


# -- 1. training beside an interrupted collection ----------------------------------------------------
def interrupted_collection(folder, episodes=2):
    """What ``collect env=two_rooms episodes=3 out=folder/two_rooms.h5`` leaves after kill -9 once two
    episodes are done: their part files (written exactly as the collector writes them) and no file."""
    c = tiny(episodes=3, seed=5, out=str(folder / "two_rooms.h5"))
    parts = folder / "two_rooms.h5.parts"
    parts.mkdir(parents=True)
    cfg_yaml = OmegaConf.to_yaml(OmegaConf.structured(c))
    for i in range(episodes):
        C.run_one(cfg_yaml, i, C.episode_seed(5, i), str(parts / f"episode_{i:06d}.h5"))
    return c, parts


@pytest.mark.slow  # over 8 s on a 2-core EPYC: make test runs it, make test-fast does not
def test_training_beside_an_interrupted_collection(tmp_path, demo):
    d = tmp_path / "D"
    c, parts = interrupted_collection(d)
    with pytest.raises(DataNotFoundError, match="interrupted collection") as err:
        find_demo_files([str(d)])
    assert str(parts) in str(err.value)
    out = cli("-m", "caveat.train", "train=quick", f"data=[{d}]", "progress=false", cwd=tmp_path)
    assert_user_error(out, "interrupted collection", "two_rooms.h5.parts")
    (d / "synthetic.h5").write_bytes(demo.read_bytes())  # a finished file beside the parts: only it is used
    assert find_demo_files([str(d)]) == [str(d / "synthetic.h5")]
    C.collect(c)  # rerunning the collection finishes the file from its parts
    assert not parts.exists() and len(find_demo_files([str(d)])) == 2


# -- 2. resume notices changed data -----------------------------------------------------------------
def test_resume_refuses_changed_demo_contents(tmp_path, monkeypatch):
    data = write_synthetic(tmp_path / "demo.h5", lengths=(20, 14, 11))
    c = tiny_run([str(data)], str(tmp_path / "runs"))
    train_until_crash(c, 4, monkeypatch)
    c.resume = True
    write_synthetic(data, lengths=(20, 14, 11, 16, 12, 13))  # same path, 3 -> 6 episodes
    with pytest.raises(CheckpointError, match="3 episodes / 45 steps when the run started, now 6 / 86"):
        train(c)
    write_synthetic(data, lengths=(20, 14, 11))
    with h5py.File(data, "a") as f:  # same sizes, another episode (as a re-collection with another seed)
        f["data/demo_0"].attrs["episode_seed"] = 99
    with pytest.raises(CheckpointError, match="same size .* but other episodes"):
        train(c)
    write_synthetic(data, lengths=(20, 14, 11))  # the original content again: resumes
    assert load_checkpoint(train(c))["step"] == 6


# -- 3. non-finite weights, plans and SDF inputs ----------------------------------------------------
def nan_policy():
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    with torch.no_grad():
        for p in policy.unet.parameters():
            p.fill_(float("nan"))
    return policy


def observation(**over):
    rng = np.random.default_rng(0)
    obs = {"points": rng.normal(0, 2, (64, 3)).astype(np.float32) + [3, 0, 0],
           "image": rng.integers(0, 255, (24, 32), dtype=np.uint8),
           "pose": np.array([0.5, -0.2, 1.2, 1, 0, 0, 0], np.float32)}
    return {**obs, **over}


def test_a_checkpoint_with_nan_weights_is_refused(demo, tmp_path):
    run = train(tiny_run([str(demo)], str(tmp_path / "runs")))
    ckpt = load_checkpoint(run)
    name = next(k for k, v in ckpt["ema"].items() if v.is_floating_point())
    ckpt["ema"][name] = torch.full_like(ckpt["ema"][name], float("nan"))
    bad = tmp_path / "nan.pt"
    torch.save({k: v for k, v in ckpt.items() if k != "path"}, bad)
    with pytest.raises(CheckpointError, match=f"ema.{name} has .* NaN/inf"):
        load_policy(bad)


@pytest.mark.parametrize("guidance", [False, True])
def test_a_non_finite_plan_is_an_error_or_a_counted_hover(guidance):
    cfg = compose(PlannerConfig, {"guidance": {"enabled": guidance}})
    planner = RecedingHorizonPlanner(nan_policy(), cfg)
    with pytest.raises(PlanError, match="non-finite plan"):
        planner.act(observation())
    hover = RecedingHorizonPlanner(nan_policy(), compose(PlannerConfig, {"guidance": {"enabled": guidance},
                                                                         "on_invalid_plan": "hover"}))
    for _ in range(2):
        plan = hover.act(observation())
        np.testing.assert_allclose(plan, np.tile([0.5, -0.2, 1.2, 0.0], (8, 1)), atol=1e-6)
    assert hover.invalid_plans == 2 and hover.prev is None


def test_sdf_clips_absurd_and_nan_points():
    pose = np.array([0.0, 0.0, 1.2, 1, 0, 0, 0])
    pts = np.array([[1e30, 0, 0], [-1e30, 1e30, 0], [np.nan, 0, 0], [2.0, 0.0, 0.0]])
    sdf = local_sdf(pts, pose, np.zeros(3), PlannerConfig().guidance)
    assert np.isfinite(sdf.values).all() and sdf.values.min() <= 0  # the one real point is an obstacle
    v, g, inside = sdf(np.array([[1e30, 0.0], [np.nan, 1.0], [0.5, 0.0]]))
    assert np.isfinite(v).all() and np.isfinite(g).all() and inside.tolist() == [False, False, True]
    ends = np.array([[1e30, 0.0, 1.2, 0.0], [np.nan, 0.0, 1.2, 0.0], [0.5, 0.0, 1.2, 0.0]])
    blocked, safe = blocked_segments(sdf, pose[:2], ends, PlannerConfig().guidance)
    assert blocked.tolist() == [True, True, False] and np.isfinite(safe).all()
    x = np.full((1, 8, 4), 1e30)
    out = guide(x, sdf, pose[:2], np.ones(4), -np.ones(4), PlannerConfig().guidance)
    assert np.isfinite(out).all()


# -- 4. two collections into one out ----------------------------------------------------------------
def test_a_second_collection_into_the_same_out_is_refused(tmp_path):
    out = tmp_path / "two_rooms.h5"
    with exclusive_lock(out, "another collection"):  # the first collection, as far as the lock can tell
        with pytest.raises(LockedError, match=f"another collection is writing {out} \\(pid {os.getpid()}\\)"):
            C.collect(tiny(episodes=1, out=str(out)))
        res = cli("-m", "caveat.expert.collect", *TINY, "episodes=1", f"out={out}", cwd=tmp_path)
        assert_user_error(res, f"another collection is writing {out} (pid {os.getpid()})")
    assert not (tmp_path / "two_rooms.h5.parts").exists() and not out.exists()
    C.collect(tiny(episodes=1, out=str(out)))  # the lock is gone with its holder
    assert out.is_file() and not (tmp_path / "two_rooms.h5.lock").exists()


def test_the_lock_dies_with_a_killed_holder(tmp_path):
    out = tmp_path / "x.h5"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\n"
                               "from caveat.common.runtime import exclusive_lock\n"
                               f"with exclusive_lock({str(out)!r}):\n    print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(LockedError, match=f"pid {holder.pid}"), exclusive_lock(out):
        pass
    holder.kill()
    holder.wait()
    with exclusive_lock(out):  # kill -9 released it: no stale lock
        pass


# -- 5. non-finite sizes in configs -----------------------------------------------------------------
def test_non_finite_config_values_are_refused_naming_the_key(tmp_path):
    with pytest.raises(ConfigError, match="env.mesh.scale"):
        sim_config(env={"family": "mesh", "mesh": {"path": "m.obj", "scale": float("inf")}})
    for key, section in [("v_max", "flight"), ("voxel", "coverage"), ("max_range", "sensors.os2")]:
        over = {}
        node = over
        for part in section.split("."):
            node = node.setdefault(part, {})
        node[key] = float("nan")
        with pytest.raises(ConfigError, match=f"{section}.{key}"):
            sim_config(**over)
    out = cli("-m", "caveat.sim.render", "env=mesh", f"env.mesh.path={ROOT}/assets/meshes/l_building.obj",
              "env.mesh.up_axis=y", "env.mesh.scale=inf", f"out={tmp_path}/x.png", cwd=tmp_path)
    assert_user_error(out, "env.mesh.scale", "finite")


# -- 6. observations the planner used to accept -----------------------------------------------------
@pytest.mark.parametrize("field,value,needle", [
    ("pose", np.array([0, 0, 1.2, 0, 0, 0, 0], np.float32), "'pose' quaternion"),
    ("pose", np.array([1e9, 0, 1.2, 1, 0, 0, 0], np.float32), "'pose' position lies beyond"),
    ("image", np.zeros((24, 32), np.float32), "'image' is float32"),
    ("image", np.zeros((24, 32, 3), np.uint8), "'image' is uint8 of shape (24, 32, 3)"),
    ("points", np.zeros((64, 2), np.float32), "'points' has shape (64, 2)"),
    ("points", np.full((64, 3), 1e9, np.float32), "'points' lies beyond"),
    ("pose", np.array(["a"] * 7), "'pose' has dtype"),
])
def test_absurd_observations_are_refused_naming_the_field(field, value, needle):
    planner = RecedingHorizonPlanner(DiffusionPolicy(tiny_model()).eval())
    with pytest.raises(ObservationError) as err:
        planner.act(observation(**{field: value}))
    assert needle in str(err.value)
    with pytest.raises(ObservationError, match="no 'image'"):
        planner.act({k: v for k, v in observation().items() if k != "image"})
    assert planner.act(observation()).shape == (8, 4)  # and the planner still works


# -- 7. smaller ones ---------------------------------------------------------------------------------
def test_a_truncated_last_checkpoint_falls_back_and_metrics_stay_unique(demo, tmp_path, capsys):
    straight = train(tiny_run([str(demo)], str(tmp_path / "a")))
    c = tiny_run([str(demo)], str(tmp_path / "b"))
    run = train(c)
    last = run / "checkpoints" / "step_00000006.pt"
    last.write_bytes(last.read_bytes()[: last.stat().st_size // 2])  # a crash mid-save on a lax filesystem
    ckpt = load_checkpoint(run)
    assert ckpt["step"] == 3 and ckpt["fallback_from"] == str(last)
    assert "using the newest intact checkpoint, step_00000003.pt" in capsys.readouterr().err
    with pytest.raises(CheckpointError, match="cannot read"):
        load_checkpoint(last)  # a file named explicitly is never swapped for another
    c.resume = True
    resumed = train(c)  # steps 3 -> 6 again
    a, b = load_checkpoint(straight), load_checkpoint(resumed)
    for name, v in a["model"].items():
        torch.testing.assert_close(b["model"][name], v, atol=0, rtol=0)
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    keys = [(r["step"], "train/loss" in r) for r in rows]
    assert len(keys) == len(set(keys)) and max(r["step"] for r in rows) == 6


def test_resume_after_a_crash_logs_each_step_once(demo, tmp_path, monkeypatch):
    c = tiny_run([str(demo)], str(tmp_path / "r"), log_every=1)
    train_until_crash(c, 5, monkeypatch)
    run = latest_run(tmp_path / "r")
    logged = [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()
              if "train/loss" in line]
    assert logged == [1, 2, 3, 4, 5]  # steps 4 and 5 were logged after the step-3 checkpoint
    c.resume = True
    train(c)
    logged = [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()
              if "train/loss" in line]
    assert logged == [1, 2, 3, 4, 5, 6]


def test_failed_collection_and_evaluation_leave_no_empty_folders(tmp_path, monkeypatch):
    def boom(*a):
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(C, "run_one", boom)
    with pytest.raises(RuntimeError, match="simulated crash"):
        C.collect(tiny(episodes=1, out=str(tmp_path / "f.h5"), on_error="raise"))
    assert not (tmp_path / "f.h5.parts").exists() and not (tmp_path / "f.h5.lock").exists()
    from caveat.config import EvalConfig
    from caveat.eval import run as R

    monkeypatch.setattr(R, "_trial", boom)
    c = compose(EvalConfig, {"planner": "random_walk", "trials": 1, "workers": 1, "progress": False,
                             "out_dir": str(tmp_path / "ev")})
    with pytest.raises(RuntimeError, match="simulated crash"):
        R.evaluate(c)
    assert not (tmp_path / "ev").exists()


def test_too_many_episodes_message_counts_them(tmp_path):
    out = tmp_path / "three.h5"
    C.collect(tiny(episodes=3, seed=5, out=str(out)))
    with pytest.raises(ConfigError, match="holds 3 episodes, the last of index 2, beyond episodes=2; ask for "
                                          "episodes=3 or more"):
        C.collect(tiny(episodes=2, seed=5, out=str(out)))


def test_user_errors_print_one_line_and_exit_2_unless_asked_for_the_traceback(tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"junk")
    out = cli("-m", "caveat.train", "train=quick", f"data=[{junk}]", "progress=false", cwd=tmp_path)
    assert_user_error(out, f"{junk} is not an HDF5 file")
    full = cli("-m", "caveat.train", "train=quick", f"data=[{junk}]", "progress=false", cwd=tmp_path,
               env={"HYDRA_FULL_ERROR": "1"})
    assert full.returncode != 0 and "Traceback" in full.stderr and "DemoFormatError" in full.stderr


# -- 8. collision termination, on its own -----------------------------------------------------------
def test_collision_terminates_only_when_asked():
    ends = {}
    for terminate in (True, False):
        cfg = sim_config(sensors={"os2": {"columns": 512}}, env={"max_steps": 100, "terminate_on_collision": terminate})
        env = CaveatEnv(cfg)
        env.reset(seed=5)
        steps, info = 0, {"collision": False}
        while steps < 99 and not info["collision"]:  # fly far along x until the cage touches a wall
            _, _, term, trunc, info = env.step(np.array([30.0, 0.0, 1.2, 0.0]))
            steps += 1
        assert info["collision"] and not trunc, "never reached a wall"
        ends[terminate] = (term, steps)
        env.close()
    assert ends[True] == (True, ends[False][1]) and ends[False][0] is False


def test_unit_quaternions_from_the_env_pass_the_planner():
    env = CaveatEnv(sim_config(sensors={"os2": {"columns": 512, "num_points": 64},
                                        "camera": {"width": 32, "height": 24}}))
    obs, _ = env.reset(seed=1)
    planner = RecedingHorizonPlanner(DiffusionPolicy(tiny_model()).eval())
    for _ in range(3):
        plan = planner.act(obs)
        assert np.isfinite(plan).all()
        obs, *_ = env.step(plan[0])
    env.close()


# -- kill -9 during training (the matrix's training row, in small) ----------------------------------
@pytest.mark.slow
def test_training_killed_with_sigkill_resumes_to_the_uninterrupted_weights(demo, tmp_path):
    import signal
    import time

    from tests.train.fixtures import tiny_model_args

    # validation only at the end (train=quick validates every 3 steps): resuming across a validation is
    # tests/train/test_train.py's resume test
    base = [sys.executable, "-m", "caveat.train", "train=quick", "train.max_steps=30", "train.ckpt_every=5",
            "train.log_every=1", "train.val_every=1000", f"data=[{demo}]", "progress=false", *tiny_model_args()]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    subprocess.run([*base, f"run_dir={tmp_path / 'a'}", f"runs_dir={tmp_path / 'ra'}"], env=env, check=True,
                   capture_output=True, timeout=600)
    cmd = [*base, f"run_dir={tmp_path / 'b'}", f"runs_dir={tmp_path / 'rb'}"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    ckpts = tmp_path / "b" / "checkpoints"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not list(ckpts.glob("step_*.pt")):
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "training finished before the kill"
    assert load_checkpoint(tmp_path / "b")["step"] < 30
    subprocess.run([*cmd, "resume=true"], env=env, check=True, capture_output=True, timeout=600)
    a, b = load_checkpoint(tmp_path / "a"), load_checkpoint(tmp_path / "b")
    assert a["step"] == b["step"] == 30
    for key in ("model", "ema"):
        for name, v in a[key].items():
            torch.testing.assert_close(b[key][name], v, atol=0, rtol=0)
    steps = [json.loads(line)["step"] for line in (tmp_path / "b" / "metrics.jsonl").read_text().splitlines()
             if "train/loss" in line]
    assert steps == list(range(1, 31))


# -- found in review --------------------------------------------------------------------------------
def test_a_damaged_file_read_in_a_loader_worker_is_one_line(tmp_path):
    """The default train.workers=2 reads demo files in worker processes: the user still gets one line."""
    from tests.train.fixtures import tiny_model_args

    data = write_synthetic(tmp_path / "demo.h5", lengths=(20, 14, 11))
    with h5py.File(data, "a") as f:  # finite at listing, NaN where a segment reads it
        pose = f["data/demo_0/obs/pose"]
        bad = pose[()]
        bad[5, 0] = np.nan
        pose[...] = bad
    model = tiny_model_args()
    out = cli("-m", "caveat.train", "train=quick", "train.workers=1", f"data=[{data}]", "progress=false", *model,
              cwd=tmp_path)
    assert_user_error(out, "demo_0", "NaN")


def test_a_new_run_into_a_run_dir_with_checkpoints_is_refused(demo, tmp_path):
    c = tiny_run([str(demo)], str(tmp_path / "runs"))
    c.run_dir = str(tmp_path / "run")
    train(c)
    with pytest.raises(ConfigError, match="already holds checkpoints .* resume=true continues"):
        train(c)
    (tmp_path / "fresh").mkdir()
    (tmp_path / "fresh" / "metrics.jsonl").write_text('{"step": 99, "train/loss": 1.0}\n')  # killed before a save
    c.run_dir = str(tmp_path / "fresh")
    train(c)
    steps = [json.loads(line)["step"] for line in (tmp_path / "fresh" / "metrics.jsonl").read_text().splitlines()]
    assert 99 not in steps and max(steps) == 6


def test_a_user_error_in_a_collection_worker_is_not_retried(tmp_path):
    c = tiny(episodes=2, out=str(tmp_path / "m.h5"))
    c.env.family, c.env.mesh.path, c.env.scene_seed = "mesh", str(tmp_path / "missing.obj"), 0
    with pytest.raises(DataNotFoundError, match="mesh file not found"):
        C.collect(c)
    assert not (tmp_path / "m.h5.parts").exists()


def test_a_torn_last_pointer_falls_back_to_the_newest_checkpoint(demo, tmp_path, capsys):
    run = train(tiny_run([str(demo)], str(tmp_path / "runs")))
    (run / "checkpoints" / "last").write_text("")
    assert load_checkpoint(run)["step"] == 6
    assert "using step_00000006.pt" in capsys.readouterr().err
