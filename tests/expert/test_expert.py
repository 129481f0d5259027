import numpy as np
import pytest

from caveat.config import ExpertConfig, sim_config
from caveat.expert.explorers import make_expert
from caveat.expert.rollout import run_expert
from caveat.sim.env import CaveatEnv

SMALL = {"length": [6.0, 6.5], "width": [4.0, 4.5]}


def small_env(family="two_rooms", **env):
    cfg = sim_config(env={"family": family, "params": SMALL if family == "two_rooms" else {}, "max_steps": 250,
                          **env},
                     sensors={"camera": {"enabled": False}, "os2": {"columns": 256, "num_points": 256}})
    return cfg, CaveatEnv(cfg)


@pytest.mark.parametrize("kind", ["fuel", "nearest_frontier"])
def test_expert_explores_a_small_scene_without_collisions(kind):
    cfg, env = small_env()
    expert = make_expert(ExpertConfig(kind=kind), cfg.flight, cfg.sensors.forward)
    ro = run_expert(env, expert, seed=0)
    assert ro.collisions == 0
    assert ro.coverage[-1] >= (95.0 if kind == "fuel" else 85.0)
    assert np.all(np.diff(ro.coverage) >= 0)
    if kind == "fuel":
        assert ro.done  # it stops on its own: no cluster with a viewpoint is left
        steps = np.linalg.norm(np.diff(np.array(ro.world)[:, :3], axis=0), axis=1)
        assert steps.max() <= cfg.flight.v_max * cfg.flight.decision_dt + 1e-6
        cmd = np.linalg.norm(np.array(ro.actions)[:, :3] - np.array(ro.poses)[:, :3], axis=1)
        assert cmd.max() <= cfg.flight.v_max * cfg.flight.decision_dt + 1e-6  # commands within 0.5 m/s
    env.close()


@pytest.mark.parametrize("seed", [0, 1])
def test_a_door_of_0_8_m_is_passed_without_contact(seed):
    """Issue 37's check: two rooms joined by one door of 0.80 m (the narrowest the building families
    draw; the planning grid keeps the cage's centre 0.2 m, its radius, from occupied voxels, which
    leaves it a lane of about 0.4 m), no clutter: from its start in one room the expert flies through
    the door, covers both rooms and touches nothing. Mutation caught: a planning inflation of 0.35 m
    (the door closed to the planner)."""
    cfg = sim_config(env={"family": "two_rooms", "params": {**SMALL, "door_width": [0.8, 0.8], "doors": [1, 1],
                                                             "clutter_density": 0.0}, "max_steps": 250},
                     sensors={"camera": {"enabled": False}, "os2": {"columns": 256, "num_points": 256}})
    env = CaveatEnv(cfg)
    expert = make_expert(ExpertConfig(), cfg.flight, cfg.sensors.forward)
    ro = run_expert(env, expert, seed=seed)
    lo, hi = env.scene.bounds
    inner = [b for b in env.scene.boxes if b.kind == "wall" and lo[0] + 0.5 < b.center[0] < hi[0] - 0.5
             and b.half[0] < b.half[1] and b.center[2] - b.half[2] < 0.5]  # the dividing wall's pieces below the lintel
    ys = sorted((b.center[1] - b.half[1], b.center[1] + b.half[1]) for b in inner)
    assert len(ys) == 2 and abs(ys[1][0] - ys[0][1] - 0.8) < 1e-6  # one door, 0.80 m wide
    split = inner[0].center[0]
    x = np.array(ro.world)[:, 0]
    assert (x < split).any() and (x > split).any()  # it was in both rooms: through the door
    assert ro.coverage[-1] >= 95.0 and ro.collisions == 0
    env.close()


@pytest.mark.slow
def test_the_expert_climbs_a_stairwell_and_completes_a_small_two_storey_building():
    """Issue 37's check: a two-storey building of 10.5 x 10.5 m (one corridor, two rooms a storey, a
    stair shaft between the storeys, no clutter) from a start on the ground floor: the expert flies up
    the stairwell into the upper storey's band, completes both storeys and touches nothing.
    Mutations caught: the map's band limited to one storey (no top_floor_z: 60.7 %, never above 1.85 m); the
    box-side rule of the planning grid removed (its walls' faces lie on the box's sides: 2 contacts)."""
    params = {"length": [10.5, 10.5], "width": [10.5, 10.5], "room_size": [3.8, 4.4], "corridors": [1, 1],
              "p_atrium": 0.0, "clutter_density": 0.0}
    cfg = sim_config(env={"family": "building_2f", "params": params, "max_steps": 400},
                     sensors={"camera": {"enabled": False}, "os2": {"columns": 256, "num_points": 256}})
    env = CaveatEnv(cfg)
    expert = make_expert(ExpertConfig(), cfg.flight, cfg.sensors.forward)
    ro = run_expert(env, expert, seed=0)
    upper = env.scene.storeys[-1]
    assert env.scene.params["opening"] == "stairwell" and upper > 2.5
    z = np.array(ro.world)[:, 2]
    assert z[0] < upper and z.max() > upper + cfg.flight.z_min  # it started below and flew the upper band
    assert ro.done and ro.coverage[-1] >= 99.0 and ro.collisions == 0
    env.close()


def test_the_expert_flies_min_snap_trajectories_without_collisions():
    """flight.trajectory=min_snap: the expert's motion check predicts the flight layer's own min-snap
    motion, so it explores the small scene as safely (slower: each waypoint is flown to rest)."""
    cfg = sim_config(env={"family": "two_rooms", "params": SMALL, "max_steps": 60},
                     sensors={"camera": {"enabled": False}, "os2": {"columns": 256, "num_points": 256}},
                     flight={"trajectory": "min_snap"})
    env = CaveatEnv(cfg)
    expert = make_expert(ExpertConfig(), cfg.flight, cfg.sensors.forward)
    ro = run_expert(env, expert, seed=0)
    env.close()
    assert ro.collisions == 0 and ro.coverage[-1] >= 95.0  # the tracker: 99.99 % in these 60 steps
    speeds = np.linalg.norm(np.diff(np.array(ro.world)[:, :3], axis=0), axis=1) / cfg.flight.decision_dt
    assert speeds.max() <= cfg.flight.v_max + 1e-9 and ro.distance[-1] > 5.0


def test_expert_rollouts_are_deterministic():
    runs = []
    for _ in range(2):
        cfg, env = small_env()
        expert = make_expert(ExpertConfig(), cfg.flight, cfg.sensors.forward)
        ro = run_expert(env, expert, seed=3, max_steps=40)
        runs.append(np.array(ro.actions))
        env.close()
    np.testing.assert_array_equal(runs[0], runs[1])


def test_unknown_expert_kind_is_rejected(tmp_path):
    from caveat.config import FlightConfig, ForwardLidarConfig
    from caveat.errors import ConfigError
    from caveat.expert.collect import collect
    from caveat.expert.explorers import make_expert
    from tests.expert.test_collect import tiny

    with pytest.raises(ConfigError, match="expert.kind must be one of .*'fuel'.*, got 'rrt'"):
        make_expert(ExpertConfig(kind="rrt"), FlightConfig(), ForwardLidarConfig())
    with pytest.raises(ConfigError, match="expert.kind"):  # before any episode is collected
        collect(tiny(episodes=1, out=str(tmp_path / "x.h5"), **{"expert.kind": "rrt"}))
    assert not list(tmp_path.iterdir())


def test_a_target_pursued_without_progress_is_banned_and_another_chosen(kind="fuel"):
    """No-progress bans (expert.progress_steps): a UAV that keeps the same target while neither its map
    grows nor it gets anywhere (here: the same scan and pose every step, an oscillation's signature)
    bans that target after progress_steps decisions and picks another; with bans off it never does.
    The bans live in the explorers' shared base class; the nearest-frontier baseline has them too.
    Mutation caught: _ban_without_progress returning early, or _is_banned always False."""
    cfg, env = small_env()
    obs, info = env.reset(seed=0)
    scan, pose = info["forward_scan"], info["pose_world"]
    for steps, expect in ((0, False), (5, True)):
        expert = make_expert(ExpertConfig(kind=kind, progress_steps=steps), cfg.flight, cfg.sensors.forward)
        lo, hi = env.scene.bounds
        expert.reset(lo, hi, env.scene.floor_z, pose, env.start_clearance)
        first = None
        chosen = []
        for _ in range(8):  # the ban comes at decision 6; the next target's, at 11
            expert.act(scan, pose)
            if expert.target is not None:
                chosen.append(np.asarray(expert.target[0], float).copy())
                first = chosen[0] if first is None else first
        assert first is not None
        assert (expert.bans > 0) is expect
        if expect:
            assert expert._is_banned(first) and np.linalg.norm(chosen[-1] - first) > expert.cfg.ban_radius
        else:
            assert all(np.allclose(c, first) for c in chosen)
    env.close()


def test_the_windowed_expert_refuses_the_switches_it_does_not_replay():
    from caveat.errors import ConfigError

    for over in ({"progress_steps": 20}, {"revive_dormant": True}):
        with pytest.raises(ConfigError, match="set expert.revive_dormant=false expert.progress_steps=0 with it"):
            ExpertConfig(window=33, **{"revive_dormant": False, "progress_steps": 0, **over})
    with pytest.raises(ConfigError, match="progress_move must be >= 0, got 20, 2000 and -1.0"):
        ExpertConfig(progress_move=-1.0)
