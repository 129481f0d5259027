"""Corrective demonstrations for exploration (DART-style noise injection, ``expert.demo_noise_*``):
the executed waypoint is perturbed, the recorded label stays the expert's waypoint from the state
actually reached, every step says who flew it, and the whole is seeded."""

import numpy as np
import pytest

from caveat.common.runtime import episode_seed
from caveat.config import CollectConfig, ExpertConfig, sim_config
from caveat.data.format import SOURCES, read_part, write_part
from caveat.expert.collect import record_episode
from caveat.expert.explorers import FrontierExpert, make_expert
from caveat.expert.rollout import run_expert
from caveat.sim.env import CaveatEnv

ENV = {"env": {"family": "two_rooms", "max_steps": 30}, "sensors": {"os2": {"columns": 256}}}
NOISE = ExpertConfig(demo_noise_p=0.6, demo_noise_pos=0.4, demo_noise_yaw_deg=20.0)


class Spy(FrontierExpert):
    """The expert with noise injection, logging the waypoint it had flown instead (None: its own)."""

    def reset(self, *a, **k):
        super().reset(*a, **k)
        self.log = []

    def perturb(self, waypoint, rng):
        moved = super().perturb(waypoint, rng)
        self.log.append(None if moved is None else moved.copy())
        return moved


class Replay(FrontierExpert):
    """The noise-free expert, made to fly the waypoints the noisy run flew (its own labels ignored)."""

    flown: list = []

    def perturb(self, waypoint, rng):
        moved = self.flown[self.steps - 1]
        return None if moved is None else self.divert(moved)


@pytest.fixture(scope="module")
def env():
    cfg = sim_config(**ENV)
    cfg.sensors.camera.enabled = False
    e = CaveatEnv(cfg)
    yield e
    e.close()


def test_labels_are_the_experts_waypoints_from_the_reached_states(env):
    cfg = env.cfg
    seed = episode_seed(0, 3)
    spy = Spy(NOISE, cfg.flight, cfg.sensors.forward)
    noisy = run_expert(env, spy, seed=seed)
    src = np.asarray(noisy.sources)
    assert noisy.collisions == 0 and noisy.steps >= 20
    assert 0.3 < (src == 1).mean() < 0.8 and noisy.perturbed == (src == 1).sum()  # p = 0.6, a few refused
    acts, flown = np.asarray(noisy.actions), np.asarray(noisy.executed)
    moved = np.linalg.norm(flown[:, :2] - acts[:, :2], axis=1)
    assert np.all(moved[src == 0] == 0) and moved[src == 1].mean() > 0.15  # labels are not what was flown
    # an independent replay: the noise-free expert flying the same waypoints labels every state the
    # same, so each label is the expert's own decision at the state the perturbations led to
    Replay.flown = spy.log
    replay = run_expert(env, Replay(ExpertConfig(), cfg.flight, cfg.sensors.forward), seed=seed)
    np.testing.assert_array_equal(np.asarray(replay.actions), acts)
    np.testing.assert_array_equal(np.asarray(replay.executed), flown)

    # and without noise the same start gives another trajectory (the noise did change the states)
    plain = run_expert(env, make_expert(ExpertConfig(), cfg.flight, cfg.sensors.forward), seed=seed)
    assert set(plain.sources) == {0}
    n = min(plain.steps, noisy.steps)
    assert not np.allclose(np.asarray(plain.actions)[:n], acts[:n])


def test_noise_injection_is_seeded_and_recorded_in_the_demo_file(env, tmp_path):
    c = CollectConfig(env=env.cfg.env, sensors=env.cfg.sensors, expert=NOISE)
    c.sensors.camera.enabled = True
    c.sensors.camera.width, c.sensors.camera.height = 32, 20
    e = CaveatEnv(c)
    expert = make_expert(c.expert, c.flight, c.sensors.forward)
    a = record_episode(c, e, expert, 0, episode_seed(0, 5))
    b = record_episode(c, e, expert, 0, episode_seed(0, 5))
    e.close()
    for name in ("actions", "executed", "source", "pose"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.attrs["perturbed_steps"] == int((a.source == SOURCES.index("perturbed")).sum()) > 0
    write_part(tmp_path / "ep.h5", a)
    back = read_part(tmp_path / "ep.h5")
    np.testing.assert_array_equal(back.source, a.source)
    np.testing.assert_array_equal(back.executed, a.executed)
