"""The servoing expert reaches the close view from seeded starts, keeps the tag in view, and stops."""

import numpy as np
import pytest

from caveat.config import CollectConfig, ExpertConfig, sim_config
from caveat.expert.collect import episode_seed, record_episode
from caveat.expert.explorers import make_expert
from caveat.expert.rollout import run_expert
from caveat.sim.env import CaveatEnv
from caveat.sim.servoing import servo_outcome

SERVO = {"env": {"family": "servoing", "max_steps": 60}, "task": "servoing", "sensors": {"os2": {"columns": 256}}}


@pytest.mark.parametrize("family", ["servoing", "servoing_test"])
def test_expert_succeeds_from_seeded_starts_without_losing_the_tag(family):
    cfg = sim_config(**{**SERVO, "env": {"family": family, "max_steps": 60}, "servoing": {"demo_noise_p": 0.0}})
    cfg.sensors.camera.enabled = False  # the expert needs no images
    env = CaveatEnv(cfg)
    expert = make_expert(ExpertConfig(kind="servoing"), cfg.flight, cfg.sensors.forward)
    for i in range(5):
        ro = run_expert(env, expert, seed=episode_seed(0, i))
        out = servo_outcome(ro.targets, ro.distance, cfg.servoing, cfg.flight.decision_dt)
        assert out["success"] and ro.done, (family, i, out)
        assert out["target_losses"] == 0 and out["visible_fraction"] == 1.0
        assert ro.collisions == 0
        # it stops at the standoff facing the tag: camera at standoff - mount from the tag's centre
        assert out["final_distance"] == pytest.approx(cfg.servoing.standoff - cfg.sensors.camera.mount[0], abs=0.03)
        assert abs(ro.targets[-1]["bearing"]) < np.radians(3)
        # it hovers at the end for hold_steps steps: the last commands repeat the standoff
        tail = np.asarray(ro.actions[-cfg.servoing.hold_steps:])
        assert np.ptp(tail[:, :3], axis=0).max() < 1e-3
        # speed limit: at most v_max * dt per step
        steps = np.linalg.norm(np.diff(np.asarray(ro.world)[:, :3], axis=0), axis=1)
        assert steps.max() <= cfg.flight.v_max * cfg.flight.decision_dt + 1e-6
    env.close()


def test_noise_injection_perturbs_execution_but_records_the_experts_waypoints():
    cfg = sim_config(**SERVO)
    cfg.sensors.camera.enabled = False
    env = CaveatEnv(cfg)
    expert = make_expert(ExpertConfig(kind="servoing"), cfg.flight, cfg.sensors.forward)
    ro = run_expert(env, expert, seed=episode_seed(0, 1))
    assert ro.perturbed > 0 and ro.done and ro.collisions == 0
    out = servo_outcome(ro.targets, ro.distance, cfg.servoing, cfg.flight.decision_dt)
    assert out["success"]
    # every label is the expert's reply to the pose it saw: recompute it from the recorded world poses
    check = make_expert(ExpertConfig(kind="servoing"), cfg.flight, cfg.sensors.forward)
    check.reset(*env.scene.bounds, env.scene.floor_z, ro.world[0], env=env)
    perturbed_somewhere = False
    for pose, action, nxt in zip(ro.world[:-1], ro.actions[:-1], ro.world[1:], strict=True):
        wp = check.act(None, pose)
        p, yaw = env.odom.to_odom(wp[:3], wp[3])
        np.testing.assert_allclose(action, [*p, yaw], atol=1e-4)
        # where the executed waypoint differed, the next pose is off the expert's straight line
        perturbed_somewhere |= np.linalg.norm(np.asarray(nxt[:2]) - wp[:2]) > 0.05
    assert perturbed_somewhere
    again = run_expert(env, expert, seed=episode_seed(0, 1))
    np.testing.assert_array_equal(np.asarray(again.actions), np.asarray(ro.actions))  # seeded
    env.close()


def test_expert_refuses_scenes_without_a_tag():
    cfg = sim_config(env={"family": "two_rooms"}, sensors={"os2": {"columns": 256}})
    env = CaveatEnv(cfg)
    env.reset(seed=0)
    expert = make_expert(ExpertConfig(kind="servoing"), cfg.flight, cfg.sensors.forward)
    with pytest.raises(ValueError, match="scene with a tag"):
        expert.reset(*env.scene.bounds, env.scene.floor_z, np.zeros(4), env=env)
    env.close()
    with pytest.raises(ValueError, match="env=servoing"):
        CaveatEnv(sim_config(env={"family": "two_rooms"}, task="servoing")).reset(seed=0)


def test_servoing_episode_record_has_the_demo_layout_and_outcome():
    from omegaconf import OmegaConf

    c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(CollectConfig),
                                            {**SERVO, "expert": {"kind": "servoing"}}))
    env = CaveatEnv(c)
    expert = make_expert(c.expert, c.flight, c.sensors.forward)
    ep = record_episode(c, env, expert, 0, episode_seed(0, 0))
    t = ep.num_samples
    assert ep.image.shape == (t, c.sensors.camera.height, c.sensors.camera.width) and ep.points.shape[0] == t
    assert ep.actions.shape == (t, 4) and ep.pose.shape == (t, 7)
    assert ep.attrs["success"] and ep.attrs["target_losses"] == 0 and ep.attrs["task"] == "servoing"
    assert ep.attrs["expert"] == "servoing"
    env.close()


def test_collect_config_checks_the_task_and_expert():
    from omegaconf import OmegaConf

    with pytest.raises(ValueError, match="expert=servoing"):
        OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(CollectConfig), {"task": "servoing"}))
    with pytest.raises(ValueError, match="task must be one of"):
        OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(CollectConfig), {"task": "inspection"}))
