import warnings
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from caveat.config import sim_config
from caveat.sim.env import CaveatEnv
from tests.conftest import FAMILIES

ROOT = Path(__file__).resolve().parents[2]  # the repository: asset paths do not depend on the cwd


def test_check_env_passes(fast_cfg):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the unnormalised action box draws a recommendation
        check_env(CaveatEnv(fast_cfg), skip_render_check=True)


def test_same_seed_same_episode_byte_for_byte(fast_cfg):
    runs = []
    for _ in range(2):
        env = CaveatEnv(fast_cfg)
        obs, info = env.reset(seed=11)
        frames = [obs]
        for k in range(4):
            obs, _, _, _, info = env.step(np.array([0.3 * (k + 1), 0.1, 1.2, 0.2 * k], np.float32))
            frames.append(obs)
        runs.append((env.scene.summary(), env.start, frames, info["coverage"]))
        env.close()
    (s1, st1, f1, c1), (s2, st2, f2, c2) = runs
    assert s1 == s2 and st1 == st2 and c1 == c2
    for a, b in zip(f1, f2, strict=True):
        for k in ("points", "image", "pose"):
            assert a[k].tobytes() == b[k].tobytes()
    env = CaveatEnv(fast_cfg)
    env.reset(seed=12)
    assert env.scene.summary() != s1
    env.close()


def test_odometry_frame_and_action_semantics(fast_cfg):
    env = CaveatEnv(fast_cfg)
    obs, info = env.reset(seed=3)
    x0, y0, z0, yaw0 = env.start
    np.testing.assert_allclose(obs["pose"], [0, 0, z0 - env.scene.floor_z, 1, 0, 0, 0], atol=1e-6)
    obs, _, _, _, info = env.step(np.array([0.3, 0.0, z0 - env.scene.floor_z, 0.0]))
    moved = info["pose_world"][:2] - np.array([x0, y0])
    assert not info["collision"] and info["collisions"] == 0  # seed 3's start has 0.3 m free ahead
    heading = np.array([np.cos(yaw0), np.sin(yaw0)])
    assert np.dot(moved, heading) == pytest.approx(0.3, abs=0.01)  # the odometry x axis: the initial heading
    assert abs(heading[0] * moved[1] - heading[1] * moved[0]) < 1e-6  # and nothing sideways
    np.testing.assert_allclose(obs["pose"][:3], [0.3, 0.0, z0 - env.scene.floor_z], atol=0.01)
    assert abs(obs["pose"][1]) < 1e-6
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0, 1, 0]))
    with pytest.raises(ValueError, match="4-D"):
        env.step(np.zeros(3))
    env.close()


def test_truncation_after_max_steps(fast_cfg):
    """Truncation on its own (collision termination: tests/reliability/test_regressions.py)."""
    cfg = sim_config(sensors={"os2": {"columns": 512}}, env={"max_steps": 3, "terminate_on_collision": True})
    env = CaveatEnv(cfg)
    obs, _ = env.reset(seed=5)
    hover = np.r_[obs["pose"][:3], 0.0]  # stay where it started: no collision
    ends = [env.step(hover)[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]
    env.close()


@pytest.mark.parametrize("family", FAMILIES + ["mesh"])
def test_every_family_steps_without_nan(family, fast_cfg):
    env_cfg = {"family": family}
    if family == "mesh":
        env_cfg["mesh"] = {"path": str(ROOT / "assets" / "meshes" / "l_building.obj"), "up_axis": "y"}
    cfg = sim_config(sensors={"os2": {"columns": 512}}, env=env_cfg)
    env = CaveatEnv(cfg)
    obs, info = env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = np.r_[rng.uniform(-1, 1, 2), 1.2, rng.uniform(-3, 3)]
        obs, r, _, _, info = env.step(a)
        assert env.observation_space.contains(obs)
        assert np.isfinite(r) and 0 <= info["coverage"] <= 100
    env.close()


def test_bad_start_is_rejected(fast_cfg):
    env = CaveatEnv(fast_cfg)
    with pytest.raises(ValueError, match="starts need"):
        env.reset(seed=0, options={"scene_seed": 0, "start": [0.05, 0.05, 1.2, 0.0]})
