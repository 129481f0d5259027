"""DAgger with the expert as labeller: a round on a tiny scene gives an ordinary demo file in which the
policy flew part of the steps and every label is the expert's waypoint at the state actually reached;
rounds fine-tune from the previous policy, keeping its normaliser, and resume."""

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from caveat.common.runtime import episode_seed
from caveat.config import CollectConfig, ExpertConfig
from caveat.data.format import SOURCES, read_episodes
from caveat.expert.collect import collect_family
from caveat.expert.explorers import FrontierExpert
from caveat.expert.rollout import run_expert
from caveat.sim.env import CaveatEnv
from tests.train.fixtures import tiny_run, write_synthetic

ROOM = {"family": "two_rooms", "max_steps": 14, "params": {"length": [6.0, 6.5], "width": [4.0, 4.5]}}
SENSORS = {"os2": {"columns": 256, "num_points": 64},
           "camera": {"width": 32, "height": 24, "native_width": 64, "native_height": 48}}


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    from caveat.train.trainer import train

    root = tmp_path_factory.mktemp("dagger")
    data = write_synthetic(root / "demo.h5")  # 64 points, 24 x 32 images: the sensors above
    return root, train(tiny_run([str(data)], str(root / "runs")))


def config(policy, beta, **kw):
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(CollectConfig), {
        "env": ROOM, "sensors": SENSORS, "episodes": 1, "seed": 3, "progress": False,
        "learner": {"policy": str(policy), "beta": beta}, **kw}))


class Replay:
    """A scripted learner that flies the waypoints a recorded episode flew, every step."""

    def __init__(self, executed):
        self.executed = list(executed)

    def reset(self, seed):
        self.t = 0

    def act(self, env, obs):
        self.t += 1
        return self.executed[self.t - 1]


def test_a_dagger_round_labels_the_states_the_policy_reached_with_the_experts_waypoints(tiny_policy):
    root, run = tiny_policy
    c = config(run, beta=0.3)
    res = collect_family(c, root / "round_0" / "two_rooms.h5")
    (ep,) = read_episodes(res.out).values()
    src = ep.source
    assert set(np.unique(src)) == {SOURCES.index("expert"), SOURCES.index("policy")}
    assert ep.attrs["policy_steps"] == int((src == 2).sum()) and ep.attrs["beta"] == 0.3
    assert ep.attrs["learner"] == str(run) and ep.attrs["collisions"] == 0
    np.testing.assert_array_equal(ep.executed[src == 0], ep.actions[src == 0])
    assert np.abs(ep.executed[src == 2] - ep.actions[src == 2]).max() > 0.05  # the policy went elsewhere

    # every state is labelled with the expert's whole 8-waypoint look-ahead from it, starting at its label;
    # each step of the look-ahead is one flyable 1 s command (at most v_max * decision_dt away)
    assert ep.plans.shape == (len(src), 8, 4)
    np.testing.assert_array_equal(ep.plans[:, 0], ep.actions)
    hops = np.linalg.norm(np.diff(ep.plans[:, :, :3], axis=1), axis=-1)
    assert hops.max() <= c.flight.v_max * c.flight.decision_dt + 1e-3 and hops.max() > 0.2
    # on the learner's steps the look-ahead is the expert's, not the path the learner then flew
    assert np.abs(ep.plans[:-1, 1][src[:-1] == 2] - ep.actions[1:][src[:-1] == 2]).max() > 0.05

    # the expert queried on the same states: a fresh expert flying the recorded waypoints labels identically
    # (its look-ahead planned on a copy: asking for it does not change the expert's own labels)
    env = CaveatEnv(c)
    expert = FrontierExpert(ExpertConfig(), c.flight, c.sensors.forward)
    ro = run_expert(env, expert, seed=episode_seed(c.seed, 0), learner=Replay(ep.executed), beta=0.0)
    np.testing.assert_allclose(np.asarray(ro.actions), ep.actions, atol=1e-6)
    np.testing.assert_allclose(np.asarray(ro.poses), ep.pose, atol=1e-6)
    ro = run_expert(env, expert, seed=episode_seed(c.seed, 0), learner=Replay(ep.executed), beta=0.0,
                    plan_horizon=8, max_steps=4)
    env.close()
    np.testing.assert_allclose(np.asarray(ro.plans), ep.plans[:4], atol=1e-6)


def test_the_look_ahead_is_what_the_expert_would_command_on_its_present_map(tiny_policy):
    """plan_ahead's waypoint k + 1 is the expert's command from where waypoint k leaves the UAV, on the
    map of this step: an independent copy, stepped by hand through decide(), gives the same plan, and
    the expert itself is left as it was."""
    import copy

    root, run = tiny_policy
    c = config(run, beta=1.0)
    env = CaveatEnv(c)
    obs, info = env.reset(seed=episode_seed(c.seed, 0))
    expert = FrontierExpert(ExpertConfig(), c.flight, c.sensors.forward)
    lo, hi = env.scene.bounds
    expert.reset(lo, hi, env.scene.floor_z, info["pose_world"], env.start_clearance)
    for _ in range(3):
        wp = expert.act(info["forward_scan"], info["pose_world"])
        p, yaw = env.odom.to_odom(wp[:3], wp[3])
        obs, _, _, _, info = env.step(np.array([*p, yaw], np.float32))
    wp = expert.act(info["forward_scan"], info["pose_world"])
    before = copy.deepcopy(expert)
    plan = expert.plan_ahead(wp, 8)
    env.close()
    by_hand, ref = [wp], copy.deepcopy(before)
    for _ in range(7):
        s = ref.predicted
        by_hand.append(ref.decide(np.array([*s.pos, s.yaw])))
    np.testing.assert_array_equal(plan, np.stack(by_hand))
    assert expert.steps == before.steps and np.array_equal(expert.map.state, before.map.state)
    assert expert.predicted.pos.tolist() == before.predicted.pos.tolist()


@pytest.mark.slow
def test_dagger_rounds_fine_tune_from_the_previous_policy_and_resume(tiny_policy, capsys):
    from caveat.config import DaggerConfig
    from caveat.dagger.rounds import run_dagger
    from caveat.train.checkpoint import load_checkpoint
    from tests.train.fixtures import tiny_model, tiny_model_args

    root, run = tiny_policy
    model = tiny_model_args()
    model.append(f"model.action_frame={tiny_model().action_frame}")  # the tiny run's (the dataclass default)
    c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(DaggerConfig), {
        "env": ROOM, "sensors": SENSORS, "seed": 3, "progress": False, "policy": str(run), "rounds": 2,
        "betas": [0.5, 0.0], "dataset": {"name": "tiny", "families": {"two_rooms": 1}},
        "base_data": [str(root / "demo.h5")], "out": str(root / "dagger"), "runs_dir": str(root / "druns"),
        "train_preset": "quick", "train_args": model + ["train.workers=0", "train.batch=8",
                                                                  "train.segment_windows=4", "train.val_windows=8"]}))
    runs = run_dagger(c)
    assert [r.name for r in runs] == ["round_0", "round_1"]
    first, base = load_checkpoint(runs[0]), load_checkpoint(run)
    # fine-tuned: the normaliser is the initial policy's, not refitted on the aggregate
    assert torch.equal(first["model"]["normalizer.low"], base["ema"]["normalizer.low"])
    assert len(first["data"]["files"]) == 2 and len(load_checkpoint(runs[1])["data"]["files"]) == 3
    (ep1,) = read_episodes(root / "dagger" / "round_1" / "two_rooms.h5").values()
    assert np.all(ep1.source == 2)  # beta 0: the round-0 policy flew every step
    assert ep1.attrs["learner"] == str(runs[0])
    again = run_dagger(c)  # a rerun keeps what is done
    assert again == runs and "is finished, kept" in capsys.readouterr().out
