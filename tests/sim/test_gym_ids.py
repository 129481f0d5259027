"""``import caveat`` registers caveat/Explore-v0 and caveat/Servo-v0 with gymnasium: gym.make builds the
environment from keyword arguments, and AsyncVectorEnv runs two of them in their own processes."""

import gymnasium as gym
import numpy as np

import caveat  # noqa: F401  (registers the ids)

SMALL = {"sensors": {"camera": {"width": 32, "height": 24}, "os2": {"columns": 256, "num_points": 64}}}


def hover(obs):
    """The waypoint that holds each pose (x, y, z, yaw) of a batch of observations."""
    p = obs["pose"]
    yaw = np.arctan2(2 * (p[..., 3] * p[..., 6] + p[..., 4] * p[..., 5]), 1 - 2 * (p[..., 5] ** 2 + p[..., 6] ** 2))
    return np.concatenate([p[..., :3], yaw[..., None]], -1).astype(np.float32)


def test_gym_make_builds_both_tasks_from_keyword_arguments():
    env = gym.make("caveat/Explore-v0", family="two_rooms", max_steps=3, flight={"trajectory": "min_snap"}, **SMALL)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs) and obs["image"].shape == (24, 32) and obs["points"].shape == (64, 3)
    assert env.unwrapped.cfg.env.family == "two_rooms" and env.unwrapped.cfg.flight.trajectory == "min_snap"
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(hover(obs))
    assert truncated and not terminated and reward >= 0
    env.close()
    servo = gym.make("caveat/Servo-v0", **SMALL)
    obs, info = servo.reset(seed=0)
    assert servo.unwrapped.cfg.task == "servoing" and "target" in info
    servo.close()


def test_async_vector_env_runs_two_environments():
    def make():  # runs in a fresh (spawned) process: import caveat there to register the ids
        import caveat  # noqa: F401, F811

        return gym.make("caveat/Explore-v0", family="two_rooms", max_steps=4, **SMALL)

    envs = gym.vector.AsyncVectorEnv([make, make], context="spawn")
    try:
        obs, info = envs.reset(seed=[3, 4])
        assert obs["points"].shape == (2, 64, 3) and obs["image"].shape == (2, 24, 32)
        assert not np.allclose(obs["points"][0], obs["points"][1])  # two seeds, two scenes
        for _ in range(2):
            act = hover(obs)
            act[:, 0] += 0.3  # a short hop forward in each odometry frame
            obs, reward, terminated, truncated, info = envs.step(act)
        assert reward.shape == (2,) and np.all(reward >= 0) and not terminated.any()
    finally:
        envs.close()
