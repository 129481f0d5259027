"""The windowed expert (``expert.window``, docs/expert.md "A windowed expert"): a map of the last W
observations only, rebuilt every step by replay."""

import numpy as np
import pytest

from caveat.config import ExpertConfig
from caveat.errors import ConfigError
from caveat.expert.explorers import make_expert
from caveat.expert.map import ExplorationMap
from caveat.geometry.occupancy import FREE, UNKNOWN
from tests.expert.test_expert import small_env

MAP_ARRAYS = ("state", "logodds", "hits", "blocked")


def fly(window: int | None, steps: int, seed: int = 0, kind: str = "fuel", observe=None):
    """Fly ``steps`` decisions of an expert (``window`` None: the field left unset) in the small scene;
    the expert and its waypoints (``observe(expert, scan, pose)`` is called before each act)."""
    cfg, env = small_env()
    plain = {"kind": kind, "revive_dormant": False, "progress_steps": 0}  # what the window replays exactly
    ec = ExpertConfig(**plain) if window is None else ExpertConfig(**plain, window=window)
    expert = make_expert(ec, cfg.flight, cfg.sensors.forward)
    obs, info = env.reset(seed=seed)
    lo, hi = env.scene.bounds
    expert.reset(lo, hi, env.scene.floor_z, info["pose_world"], env.start_clearance)
    wps = []
    for _ in range(steps):
        if observe is not None:
            observe(expert, info["forward_scan"], np.asarray(info["pose_world"], float))
        wp = expert.act(info["forward_scan"], info["pose_world"])
        wps.append(wp)
        p, yaw = env.odom.to_odom(wp[:3], wp[3])
        obs, _, term, trunc, info = env.step(np.array([*p, yaw], np.float32))
        if term or trunc:
            break
    env.close()
    return expert, np.array(wps)


def test_window_defaults_to_the_whole_episode_and_flies_todays_expert():
    assert ExpertConfig().window == 0
    _, default = fly(None, 12)
    _, zero = fly(0, 12)
    np.testing.assert_array_equal(default, zero)


@pytest.mark.parametrize("kind", ["fuel", "nearest_frontier"])
def test_a_window_longer_than_the_episode_reproduces_the_whole_episode_expert(kind):
    """The replay reproduces incremental integration: the same map arrays, clusters and (so) waypoints."""
    whole, w0 = fly(0, 10, kind=kind)
    windowed, w1 = fly(50, 10, kind=kind)
    assert len(windowed._window) == len(w1) == 10
    for name in MAP_ARRAYS:
        np.testing.assert_array_equal(getattr(windowed.map, name), getattr(whole.map, name), err_msg=name)
    assert sorted(windowed.frontiers.clusters) == sorted(whole.frontiers.clusters)
    np.testing.assert_array_equal(w1, w0)


def test_a_short_window_maps_only_the_last_observations():
    """W = 3 after 8 steps: the map equals one built by the test itself from the last 3 recorded
    observations (each scan integrated, the cage carved free; the start's clearance is gone with
    the first observation), and voxels seen only earlier are unknown again."""
    recorded = []

    def observe(expert, scan, pose):
        recorded.append((scan.origin.copy(), scan.endpoints.copy(), scan.hit.copy(), pose.copy()))

    windowed, _ = fly(3, 8, observe=observe)
    whole, _ = fly(0, 8)
    assert len(recorded) == 8
    lo, hi, floor_z, top_floor_z = windowed._box
    ref = ExplorationMap(lo, hi, floor_z, ExpertConfig(revive_dormant=False, progress_steps=0), top_floor_z)
    r = windowed.flight.radius
    for origin, ends, hit, pose in recorded[-3:]:
        ref.integrate(origin, ends, hit)
        lo, hi = ref.cell(pose[:3] - r), ref.cell(pose[:3] + r)  # the cage's own volume is free
        axes = [np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)]
        idx = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        idx = idx[np.linalg.norm(ref.center(idx) - pose[:3], axis=1) <= r]
        idx = idx[ref.state[tuple(idx.T)] == UNKNOWN]
        if len(idx):
            ref.state[tuple(idx.T)] = FREE
            ref._update_blocked(lo, hi)
    for name in MAP_ARRAYS:
        np.testing.assert_array_equal(getattr(windowed.map, name), getattr(ref, name), err_msg=name)
    forgotten = (whole.map.state != UNKNOWN) & (windowed.map.state == UNKNOWN)
    assert forgotten.sum() > 100  # the first five scans' space is unknown again
    assert (windowed.map.state != UNKNOWN).sum() < (whole.map.state != UNKNOWN).sum()


def test_plan_ahead_works_on_a_windowed_expert():
    expert, wps = fly(3, 4)
    plan = expert.plan_ahead(wps[-1], 4)
    assert plan.shape == (4, 4) and np.isfinite(plan).all()
    assert len(expert._window) == 3  # the copy planned: the expert is unchanged


def test_a_negative_window_is_refused():
    with pytest.raises(ConfigError, match=r"expert\.window"):
        ExpertConfig(window=-1)


def test_the_evaluation_flies_the_windowed_expert():
    """``python -m caveat.eval planner=expert expert.window=33``: the override reaches the evaluation's
    expert (``_MapPlanner`` merges ``cfg.expert`` under its kind and the trial's step cap)."""
    from caveat.config import EvalConfig, compose_entry, to_object
    from caveat.eval.adapters import planner_class

    cfg = to_object(compose_entry("eval", ["planner=expert", "expert.window=33", "expert.revive_dormant=false",
                                           "expert.progress_steps=0"]))
    assert isinstance(cfg, EvalConfig)
    planner = planner_class(cfg.planner)(cfg)
    assert planner.expert.cfg.window == 33 and planner.expert.cfg.kind == "fuel"
