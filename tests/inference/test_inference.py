import numpy as np
import pytest
import torch

from caveat.config import GuidanceConfig, PlannerConfig, RollingConfig, sim_config
from caveat.errors import ConfigError
from caveat.eval.adapters import _current_odom, would_collide
from caveat.inference.fallback import fallback_waypoint
from caveat.inference.receding_horizon import RecedingHorizonPlanner, rolling_init
from caveat.inference.sdf import LocalSDF, blocked_segments, guide, local_sdf
from caveat.models.policy import DiffusionPolicy
from caveat.sim.env import CaveatEnv
from tests.train.fixtures import tiny_model

CELL = 0.05


def test_rolling_init_shifts_keeps_and_noises_with_the_papers_amplitudes():
    b, h = 20000, 8
    prev = torch.arange(h, dtype=torch.float32).repeat(b, 4, 1).permute(0, 2, 1).contiguous() / 10  # (B, H, 4)
    cfg = RollingConfig()
    out = rolling_init(prev, cfg, torch.Generator().manual_seed(0))
    assert out.shape == (b, h, 4)
    # the first N_fixed = 3 are the shifted previous plan, exactly
    torch.testing.assert_close(out[:, :3], prev[:, 1:4])
    # the next four: shifted plan plus noise of amplitude 0.1, 0.325, 0.55, 0.775
    for j, amp in enumerate(cfg.amplitudes):
        k = 3 + j
        dev = out[:, k] - prev[:, k + 1]
        assert abs(dev.mean()) < 0.02 and dev.std().item() == pytest.approx(amp, rel=0.03)
    # the last one: fresh standard Gaussian noise, nothing of the old plan
    last = out[:, 7]
    assert abs(last.mean()) < 0.02 and last.std().item() == pytest.approx(1.0, rel=0.03)
    # seeded
    again = rolling_init(prev, cfg, torch.Generator().manual_seed(0))
    torch.testing.assert_close(out, again)


def wall_points(x0=2.0, x1=2.6, y=(-6.0, 6.0), step=0.02):
    """A thick wall x in [x0, x1] as a dense 2-D point set."""
    xs, ys = np.meshgrid(np.arange(x0, x1 + 1e-9, step), np.arange(y[0], y[1] + 1e-9, step), indexing="ij")
    return np.stack([xs.ravel(), ys.ravel()], 1)


@pytest.fixture(scope="module")
def wall_sdf():
    return LocalSDF.from_points(wall_points(), np.zeros(2), extent=6.0, cell=CELL)


def test_sdf_sign_and_gradient_match_an_analytic_wall(wall_sdf):
    x = np.linspace(-1.0, 1.8, 15)
    pts = np.stack([x, np.linspace(-2, 2, 15)], 1)
    v, g, inside = wall_sdf(pts)
    assert inside.all()
    np.testing.assert_allclose(v, 2.0 - x, atol=1.5 * CELL)  # distance to the wall face, metres
    np.testing.assert_allclose(g, np.tile([-1.0, 0.0], (15, 1)), atol=0.05)  # unit, pointing away
    v_in, _, _ = wall_sdf(np.array([[2.3, 0.0], [2.2, 1.0]]))
    assert (v_in < 0).all()  # inside the obstacle: negative
    _, _, inside = wall_sdf(np.array([[6.5, 0.0], [0.0, -6.5]]))
    assert not inside.any()


def test_local_sdf_keeps_only_the_flight_altitude_band():
    pose = np.array([0.0, 0.0, 1.2, 1.0, 0.0, 0.0, 0.0])
    wall = wall_points(y=(-2, 2))
    at_altitude = np.c_[wall, np.full(len(wall), -0.12)]  # sensor frame; the sensor sits 0.12 m up
    above = np.c_[wall - [1.5, 0.0], np.full(len(wall), 0.7)]  # a shelf 0.82 m higher: ignored
    sdf = local_sdf(np.r_[at_altitude, above], pose, np.array([0.0, 0.0, 0.12]), GuidanceConfig())
    v, _, _ = sdf(np.array([[0.0, 0.0], [1.0, 0.0]]))
    np.testing.assert_allclose(v, [2.0, 1.0], atol=1.5 * CELL)


def test_sdf_follows_the_pose_yaw():
    yaw = np.pi / 2  # the sensor's +x points along odometry +y
    pose = np.array([1.0, 0.5, 1.2, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    wall = wall_points(y=(-2, 2))
    sdf = local_sdf(np.c_[wall, np.zeros(len(wall))], pose, np.zeros(3), GuidanceConfig())
    v, _, _ = sdf(np.array([[1.0, 0.5 + 1.0]]))  # 1 m toward the wall, which lies 2 m ahead in y
    assert v[0] == pytest.approx(1.0, abs=1.5 * CELL)


SCALE, LOW = np.array([5.0, 5.0, 1.0, np.pi]), np.array([-5.0, -5.0, 0.0, -np.pi])  # metric = 5 x on x, y


def to_norm(p):
    p = np.asarray(p, float)
    return (p - LOW) / SCALE - 1.0


def to_metric(x):
    return (np.asarray(x) + 1.0) * SCALE + LOW


def test_guidance_pushes_close_waypoints_out_and_leaves_far_ones_untouched(wall_sdf):
    cfg = GuidanceConfig()
    plan = np.array([[1.0, 0.0, 1.2, 0.3], [1.7, 0.5, 1.1, 0.1], [1.8, -1.0, 1.3, -0.2], [0.2, 1.0, 1.2, 0.0]])
    x = to_norm(plan)[None]
    out = guide(x, wall_sdf, np.zeros(2), SCALE, LOW, cfg)
    after = to_metric(out[0])
    before_v, _, _ = wall_sdf(plan)
    after_v, _, _ = wall_sdf(after)
    near = before_v < cfg.d_min
    assert near.tolist() == [False, True, True, False]
    assert (after_v[near] > before_v[near] + 0.05).all()  # clearance grows ...
    np.testing.assert_allclose(after_v[near], before_v[near] + cfg.factor * (cfg.d_min - before_v[near]), atol=0.03)
    np.testing.assert_allclose(after[near, 1], plan[near, 1], atol=0.02)  # ... along the wall's normal
    np.testing.assert_array_equal(out[0, ~near], x[0, ~near])  # beyond d_min: untouched
    np.testing.assert_array_equal(out[0, :, 2:], x[0, :, 2:])  # z and yaw: never touched


def test_blocked_segments_through_out_of_grid_and_along_a_wall(wall_sdf):
    cfg = GuidanceConfig()
    ends = np.array([[1.0, 0.5],     # free, far from everything
                     [3.0, 0.0],     # through the wall
                     [-6.5, 0.0],    # leaves the 6 m grid
                     [1.7, 1.0]])    # ends 0.3 m from the wall: fine
    blocked, safe = blocked_segments(wall_sdf, np.zeros(2), ends, cfg)
    assert blocked.tolist() == [False, True, True, False]
    assert safe[1, 0] < 2.0 and safe[1, 0] > 1.8  # last free sample before the wall face
    np.testing.assert_allclose(safe[[0, 3]], ends[[0, 3]])
    # running along the wall at 0.15 m clearance: blocked after 0.4 m, not before
    start = np.array([1.85, 0.0])
    along = np.array([[1.85, 1.0], [1.85, 0.3]])
    blocked, _ = blocked_segments(wall_sdf, start, along, cfg)
    assert blocked.tolist() == [True, False]


def test_guidance_moves_blocked_waypoints_toward_the_uav(wall_sdf):
    cfg = GuidanceConfig()
    plan = np.array([[1.0, 0.0, 1.2, 0.0], [3.0, 0.0, 1.2, 0.0]])  # the second is beyond the wall
    out = to_metric(guide(to_norm(plan)[None], wall_sdf, np.zeros(2), SCALE, LOW, cfg)[0])
    assert np.linalg.norm(out[1, :2]) < np.linalg.norm(plan[1, :2]) - 0.4
    assert abs(out[1, 1]) < 1e-6  # along its segment from the UAV


def test_fallback_never_returns_a_colliding_motion():
    rng = np.random.default_rng(0)

    def collides(w):  # obstacles: x > 1 and y > 1, a corner
        return bool(w[0] > 1.0 or w[1] > 1.0)

    for _ in range(200):
        cur = np.r_[rng.uniform(-1, 0.99, 2), 1.2, rng.uniform(-np.pi, np.pi)]
        plan = np.c_[cur[:2] + np.cumsum(rng.normal(0, 0.5, (8, 2)), 0), np.full(8, 1.2), np.zeros(8)]
        wp, replaced = fallback_waypoint(cur, plan, collides, step=0.5)
        assert not collides(wp)
        assert replaced == collides(plan[0])
        if not replaced:
            np.testing.assert_array_equal(wp, plan[0])


def test_fallback_follows_the_predicted_motion():
    cur = np.array([0.8, 0.0, 1.2, 0.0])
    plan = np.array([[1.3, 0.0, 1.2, 0.0]] + [[0.8 + 0.3 * k, 0.4 * k, 1.2, 0.0] for k in range(2, 9)])

    def collides(w):
        return w[0] > 1.0

    wp, replaced = fallback_waypoint(cur, plan, collides, step=0.5)
    assert replaced and not collides(wp)
    assert wp[1] > 0.3  # the plan turns left along the wall: so does the fallback


def test_fallback_with_the_simulators_exact_collision_test():
    cfg = sim_config(sensors={"os2": {"columns": 256}, "camera": {"enabled": False}}, env={"family": "two_rooms"})
    env = CaveatEnv(cfg)
    rng = np.random.default_rng(1)
    replaced = 0
    for seed in range(2):
        _, info = env.reset(seed=seed)
        heading = rng.uniform(-np.pi, np.pi)
        for _ in range(25):  # fly straight until a wall is in the way, then keep pushing along it
            cur = _current_odom(env)
            direction = np.array([np.cos(heading), np.sin(heading)])
            plan = np.c_[cur[:2] + 0.5 * np.arange(1, 9)[:, None] * direction, np.full(8, cur[2]),
                         np.full(8, heading)]
            wp, r = fallback_waypoint(cur, plan, lambda w: would_collide(env, w), step=0.5)
            assert not would_collide(env, wp)
            replaced += r
            _, _, _, _, info = env.step(wp.astype(np.float32))
        assert info["collisions"] == 0
    assert replaced >= 5  # the walls were met: the fallback was exercised
    env.close()


def test_planner_caches_features_and_rolls_its_plans():
    """Three steps of a planner: the feature cache fills, and each plan after the first starts its
    denoising from the previous plan, rolled (Eq. 2): the initialisation handed to the sampler holds the
    previous plan, seen from the new pose and normalized, shifted by one for its first n_fixed = 3
    waypoints, exactly. The same planner with ``rolling.enabled=false`` starts every plan from fresh
    noise: the same first plan, a different second one.

    Mutation caught: ``act()`` ignoring the previous plan (rolling switched off inside it: no
    initialisation reaches the sampler)."""
    rng = np.random.default_rng(0)

    def obs(k):
        return {"points": rng.normal(0, 2, (64, 3)).astype(np.float32) + [3, 0, 0],
                "image": rng.integers(0, 255, (24, 32), dtype=np.uint8),
                "pose": np.array([0.1 * k, 0, 1.2, 1, 0, 0, 0], np.float32)}

    observations = [obs(k) for k in range(3)]

    def run(rolling: bool):
        torch.manual_seed(0)  # the same weights for both planners
        policy = DiffusionPolicy(tiny_model()).eval()
        planner = RecedingHorizonPlanner(policy, PlannerConfig(guidance=GuidanceConfig(enabled=True),
                                                               rolling=RollingConfig(enabled=rolling)))
        inits, real = [], planner.policy.sample_from_state

        def spy(h, init=None, **kw):  # what act() hands the sampler as its starting sample
            inits.append(None if init is None else init.clone())
            return real(h, init=init, **kw)

        planner.policy.sample_from_state = spy
        return planner, [planner.act(o) for o in observations], inits

    planner, plans, inits = run(rolling=True)
    assert all(p.shape == (8, 4) and np.isfinite(p).all() for p in plans)
    assert planner.steps == 3 and len(planner.latency_ms) == 3
    assert (planner.cache[0, :-3] == 0).all() and (planner.cache[0, -3:] != 0).any(dim=-1).all()
    n_fixed = planner.cfg.rolling.n_fixed
    assert inits[0] is None and all(i is not None and i.shape == (1, 8, 4) for i in inits[1:])
    pol = planner.policy
    for k in (1, 2):
        pose = torch.as_tensor(observations[k]["pose"])[None]
        rolled = pol.normalizer.normalize(pol.plan_to_model(torch.as_tensor(plans[k - 1])[None], pose))
        torch.testing.assert_close(inits[k][:, :n_fixed], rolled[:, 1:1 + n_fixed].to(inits[k].dtype))
    _, fresh, fresh_inits = run(rolling=False)
    assert all(i is None for i in fresh_inits)
    np.testing.assert_allclose(fresh[0], plans[0], atol=1e-6)  # no previous plan yet: the same sample
    assert not np.allclose(fresh[1], plans[1], atol=1e-3)  # rolled from the first plan, or not: differ
    planner.reset(seed=5)
    assert planner.prev is None and (planner.cache == 0).all()


def test_guidance_in_the_local_frame_moves_waypoints_as_in_the_odometry_frame(wall_sdf):
    cfg = GuidanceConfig()
    plan = np.array([[1.0, 0.0], [1.7, 0.5], [1.8, -1.0], [3.0, 0.2]])  # odometry metres
    odom_out = to_metric(guide(to_norm(np.c_[plan, np.zeros((4, 2))])[None], wall_sdf, np.zeros(2), SCALE, LOW,
                               cfg)[0])[:, :2]
    origin, yaw = np.array([0.3, -0.2]), 0.7
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    local = (plan - origin) @ rot  # odometry -> the frame of a pose at origin, heading yaw
    out = guide(to_norm(np.c_[local, np.zeros((4, 2))])[None], wall_sdf, np.zeros(2), SCALE, LOW, cfg, origin, yaw)
    np.testing.assert_allclose(to_metric(out[0])[:, :2] @ rot.T + origin, odom_out, atol=1e-9)
    assert not np.allclose(odom_out, plan)  # the case moves waypoints at all


def _walk(k):
    """Observations of a UAV flying along +x at 0.5 m per step (the same scan and image)."""
    rng = np.random.default_rng(0)
    pts, img = rng.normal(0, 2, (64, 3)).astype(np.float32) + [3, 0, 0], rng.integers(0, 255, (24, 32), np.uint8)
    return {"points": pts, "image": img, "pose": np.array([0.5 * k, 0, 1.2, 1, 0, 0, 0], np.float32)}


def _loop_reference(xy, distance, move):
    """Steps at which a loop is found, by brute force: from the stretch's first step s, the latest step
    i >= s with at least ``distance`` of path from i to t, and the UAV at t within ``move`` of i."""
    path = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))]
    found, s = [], 0
    for t in range(len(xy)):
        ok = [i for i in range(s, t + 1) if path[t] - path[i] >= distance]
        if ok and np.linalg.norm(xy[t] - xy[ok[-1]]) < move:
            found.append(t)
            s = t
    return found


def test_episode_history_flies_the_window_until_it_is_full_then_carries_the_grus_state():
    torch.manual_seed(0)
    cfg = tiny_model()
    cfg.window = 4
    policy = DiffusionPolicy(cfg).eval()
    window = RecedingHorizonPlanner(policy, PlannerConfig())
    episode = RecedingHorizonPlanner(policy, PlannerConfig(history="episode"))
    rng = np.random.default_rng(1)
    seen = [{**_walk(k), "image": rng.integers(0, 255, (24, 32), np.uint8)} for k in range(9)]
    plans = [(window.act(o), episode.act(o)) for o in seen]
    for k in range(cfg.window - 1):  # the window still holds padding: the very same plans
        np.testing.assert_array_equal(*plans[k])
    np.testing.assert_allclose(*plans[cfg.window - 1], atol=1e-5)  # full window = the episode so far
    assert np.abs(plans[-1][0] - plans[-1][1]).max() > 1e-4  # beyond the window: the state remembers more
    with torch.no_grad():  # an independent reference: the GRU over all nine observations from a zero state
        z = torch.stack([policy.encode(torch.as_tensor(o["points"])[None], torch.as_tensor(o["image"])[None],
                                       torch.as_tensor(o["pose"])[None])[0] for o in seen])[None]
        torch.testing.assert_close(episode.carried[-1], policy.gru(z)[1][-1], atol=1e-5, rtol=1e-5)
    episode.reset()
    assert episode.carried is None
    with pytest.raises(ConfigError, match="history=episode needs inference.backend=torch"):
        PlannerConfig(history="episode", backend="onnx")
    with pytest.raises(ConfigError, match="window or episode"):
        PlannerConfig(history="all")
