import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from omegaconf import OmegaConf

from caveat.config import CollectConfig
from caveat.data.format import DemoFormatError, check_file, read_episodes
from caveat.expert import collect as C

TINY = ["env=two_rooms", "+env.params.length=[6.0,6.5]", "+env.params.width=[4.0,4.5]", "env.max_steps=12",
        "sensors.os2.columns=256", "sensors.os2.num_points=128", "sensors.camera.width=64",
        "sensors.camera.height=40", "sensors.forward.columns=48", "sensors.forward.rows=32", "progress=false"]


def tiny(**kw) -> CollectConfig:
    dot = OmegaConf.from_dotlist([o.lstrip("+") for o in TINY if not o.startswith("env=")]
                                 + [f"{k}={v}" for k, v in kw.items()])
    base = OmegaConf.structured(CollectConfig)
    return OmegaConf.to_object(OmegaConf.merge(base, {"env": {"family": "two_rooms"}}, dot))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "two_rooms.h5"
    C.collect(tiny(episodes=3, seed=5, out=str(out)))
    return out


def test_layout_and_attributes(reference):
    attrs = check_file(reference)
    assert attrs["env_family"] == "two_rooms" and "expert" in attrs["config"]
    eps = read_episodes(reference)
    assert sorted(eps) == [0, 1, 2]
    for i, ep in eps.items():
        t = ep.num_samples
        assert 0 < t <= 12
        assert ep.points.shape == (t, 128, 3) and ep.image.shape == (t, 40, 64) and ep.image.dtype == np.uint8
        assert ep.pose.shape == (t, 7) and ep.actions.shape == (t, 4)
        assert ep.attrs["episode_seed"] == C.episode_seed(5, i) and ep.attrs["collisions"] == 0
        assert len(ep.attrs["start_pose"]) == 4 and 0 < ep.attrs["coverage"] <= 100
        np.testing.assert_allclose(ep.pose[0, :3], [0, 0, 1.2], atol=1e-5)  # odometry frame at the start
        step = np.linalg.norm(ep.actions[:, :3] - ep.pose[:, :3], axis=1)
        assert step.max() <= 0.5 + 1e-5  # 1 Hz commands at <= 0.5 m/s
    with h5py.File(reference, "r") as f:
        assert f["data/demo_0/obs/image"].chunks == (1, 40, 64)


def test_any_episode_can_be_regenerated_alone(reference):
    ep = C.regenerate(tiny(episodes=3, seed=5), 2)
    stored = read_episodes(reference)[2]
    np.testing.assert_array_equal(ep.actions, stored.actions)
    np.testing.assert_array_equal(ep.image, stored.image)
    assert ep.attrs["scene_seed"] == stored.attrs["scene_seed"]


def test_a_process_pool_gives_the_serial_file(reference, tmp_path):
    two = tmp_path / "pool.h5"
    C.collect(tiny(episodes=3, seed=5, out=str(two), workers=2))
    assert two.read_bytes() == reference.read_bytes()


@pytest.mark.slow  # over 8 s on a 2-core EPYC: make test runs it, make test-fast does not
@pytest.mark.xdist_group("ray")
def test_ray_gives_the_serial_file(reference, tmp_path):
    pytest.importorskip("ray")  # [ray]: make test installs it (a skip fails under CI)
    ray_out = tmp_path / "ray.h5"
    C.collect(tiny(episodes=3, seed=5, out=str(ray_out), workers=2, runner="ray"))
    assert ray_out.read_bytes() == reference.read_bytes()


def test_resume_after_kill_9_gives_the_uninterrupted_file(reference, tmp_path):
    out = tmp_path / "killed.h5"
    cmd = [sys.executable, "-m", "caveat.expert.collect", *TINY, "episodes=3", "seed=5", f"out={out}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    parts = tmp_path / "killed.h5.parts"
    deadline = time.time() + 240
    while time.time() < deadline and not list(parts.glob("episode_*.h5")) and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert list(parts.glob("episode_*.h5")), "the collector never finished an episode"
    assert not out.exists() or len(read_episodes(out)) < 3
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert out.read_bytes() == reference.read_bytes()
    assert not parts.exists()


def test_extending_a_file_keeps_its_episodes(reference, tmp_path):
    out = tmp_path / "grow.h5"
    C.collect(tiny(episodes=2, seed=5, out=str(out)))
    r = C.collect(tiny(episodes=3, seed=5, out=str(out)))[0]
    assert r.collected == 1 and out.read_bytes() == reference.read_bytes()


def test_foreign_corrupt_or_mismatched_out_is_never_overwritten(reference, tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"precious data")
    with pytest.raises(DemoFormatError):
        C.collect(tiny(episodes=1, out=str(junk)))
    assert junk.read_bytes() == b"precious data"
    other = tmp_path / "other.h5"
    other.write_bytes(reference.read_bytes())
    with pytest.raises(DemoFormatError, match="different configuration"):
        C.collect(tiny(episodes=3, seed=6, out=str(other)))
    assert other.read_bytes() == reference.read_bytes()


def test_failing_worker_is_reported_with_its_seed_and_retried_or_skipped(tmp_path, monkeypatch, capsys):
    real = C.run_one
    calls = {"n": 0}

    def flaky(cfg_yaml, index, seed, part):
        if index == 1:
            calls["n"] += 1
            if calls["n"] == 1 or os.environ.get("ALWAYS"):
                raise RuntimeError("simulated crash")
        return real(cfg_yaml, index, seed, part)

    monkeypatch.setattr(C, "run_one", flaky)
    out = tmp_path / "retry.h5"
    r = C.collect(tiny(episodes=2, seed=5, out=str(out)))[0]
    text = capsys.readouterr().out
    assert f"seed {C.episode_seed(5, 1)}" in text and "retrying" in text
    assert r.episodes == 2 and not r.skipped
    monkeypatch.setenv("ALWAYS", "1")
    out2 = tmp_path / "skip.h5"
    r = C.collect(tiny(episodes=2, seed=5, out=str(out2), on_error="skip"))[0]
    assert r.skipped == [1] and sorted(read_episodes(out2)) == [0]
    with pytest.raises(RuntimeError, match="simulated crash"):
        C.collect(tiny(episodes=2, seed=5, out=str(tmp_path / "fail.h5"), on_error="raise"))


def test_stats_cli_prints_table_one(reference):
    out = subprocess.run([sys.executable, "-m", "caveat.data.stats", str(reference)], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and "two_rooms" in out.stdout and "Median" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "caveat.data.stats", str(reference) + ".missing"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "no such demo file" in bad.stderr


def test_identity_ignores_the_mesh_settings_of_a_procedural_family():
    def cfg(family, up):
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(CollectConfig),
                                                   {"env": {"family": family, "mesh": {"up_axis": up,
                                                                                       "path": "x.obj"}}}))

    assert C.identity(cfg("two_rooms", "y")) == C.identity(cfg("two_rooms", "z"))  # cannot change the episodes
    assert C.identity(cfg("mesh", "y")) != C.identity(cfg("mesh", "z"))
    assert C.identity(cfg("two_rooms", "y")) != C.identity(cfg("four_rooms", "y"))


def test_files_written_before_a_key_existed_keep_their_identity():
    """A file records the identity of its collection. Keys added later (noise injection, the learner,
    the ONNX backend) are left out of it at the value that earlier files had in effect, so those files
    can still be extended or resumed; a real difference, or a DAgger file of the old labels, still differs."""
    import yaml

    plain = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(CollectConfig), {"env": {"family": "two_rooms"}}))
    now = C.identity(plain)
    old = yaml.safe_load(OmegaConf.to_yaml(OmegaConf.structured(plain)))  # everything, as an older version wrote it
    for key in ("workers", "out", "dataset", "learner"):
        old.pop(key)
    for key in ("demo_noise_p", "demo_noise_pos", "demo_noise_yaw_deg"):
        old["expert"].pop(key)
    assert "mesh" in old["env"] and "learner" not in old and "demo_noise_p" not in yaml.safe_load(now)["expert"]
    assert C.same_identity(yaml.safe_dump(old), now)
    old["seed"] = 7
    assert not C.same_identity(yaml.safe_dump(old), now)
    assert not C.same_identity("not: [yaml", now) and not C.same_identity("", now)

    dagger = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(CollectConfig), {"learner": {"policy": "p"}}))
    before = yaml.safe_load(C.identity(dagger))
    assert before["learner"].pop("plan_labels") is True  # an old DAgger file: next-waypoint labels only
    assert not C.same_identity(yaml.safe_dump(before), C.identity(dagger))
    dagger.learner.plan_labels = True
    stored = yaml.safe_load(OmegaConf.to_yaml(OmegaConf.structured(dagger)))  # as a round written before history
    assert stored["learner"]["inference"].pop("history") == "window"
    assert C.same_identity(yaml.safe_dump(stored), C.identity(dagger))
    dagger.learner.inference.history = "episode"  # a learner that remembers its episode flies other episodes
    assert not C.same_identity(yaml.safe_dump(stored), C.identity(dagger))

    # expert switches removed after their study (vertical-frontiers.md): a file written with them off
    # keeps its identity; one written with one on does not
    removed = yaml.safe_load(now)
    removed["expert"].update(vp_lift=0.0, clear_views=0, view_incidence=0.0)
    assert C.same_identity(yaml.safe_dump(removed), now)
    removed["expert"]["clear_views"] = 2
    assert not C.same_identity(yaml.safe_dump(removed), now)
