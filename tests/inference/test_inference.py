import numpy as np
import pytest
import torch

from caveat.config import EscapeConfig, GuidanceConfig, NoveltyConfig, PlannerConfig, RollingConfig, sim_config
from caveat.errors import ConfigError
from caveat.eval.planners import _current_odom, would_collide
from caveat.inference.fallback import fallback_waypoint
from caveat.inference.planner import RecedingHorizonPlanner, free_waypoints, novelty_score, pace_plan, rolling_init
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
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    planner = RecedingHorizonPlanner(policy, PlannerConfig(guidance=GuidanceConfig(enabled=True)))
    rng = np.random.default_rng(0)

    def obs(k):
        return {"points": rng.normal(0, 2, (64, 3)).astype(np.float32) + [3, 0, 0],
                "image": rng.integers(0, 255, (24, 32), dtype=np.uint8),
                "pose": np.array([0.1 * k, 0, 1.2, 1, 0, 0, 0], np.float32)}

    plans = [planner.act(obs(k)) for k in range(3)]
    assert all(p.shape == (8, 4) and np.isfinite(p).all() for p in plans)
    assert planner.steps == 3 and len(planner.latency_ms) == 3
    assert (planner.cache[0, :-3] == 0).all() and (planner.cache[0, -3:] != 0).any(dim=-1).all()
    planner.reset(seed=5)
    assert planner.prev is None and (planner.cache == 0).all()


def test_pace_stretches_short_hops_along_the_plans_own_path():
    cur = np.array([0.0, 0.0, 1.0, 0.0])
    # an L-shaped plan of 0.2 m hops: 4 along x, then 4 along y, the heading turning 0.1 rad per hop
    xy = [(0.2 * k, 0.0) for k in range(1, 5)] + [(0.8, 0.2 * k) for k in range(1, 5)]
    plan = np.array([[x, y, 1.0, 0.1 * k] for k, (x, y) in enumerate(xy, 1)])
    paced = pace_plan(plan, cur, 0.5)
    # 0.5, 1.0 and 1.5 m along the path, round the corner; headings from the same arc positions
    np.testing.assert_allclose(paced[:3], [[0.5, 0, 1, 0.25], [0.8, 0.2, 1, 0.5], [0.8, 0.7, 1, 0.75]], atol=1e-9)
    np.testing.assert_allclose(paced[3:], np.tile(plan[-1], (5, 1)), atol=1e-9)  # never past the plan's end
    on_path = (np.isclose(paced[:, 1], 0) & (paced[:, 0] <= 0.8 + 1e-9)) | np.isclose(paced[:, 0], 0.8)
    assert on_path.all()
    assert np.allclose(pace_plan(plan, cur, 0.2), plan) and np.allclose(pace_plan(plan, cur, 0.0), plan)
    spin = np.tile([0.0, 0.0, 1.0, 0.3], (8, 1))  # a turn on the spot has no path to stretch along
    assert np.allclose(pace_plan(spin, cur, 0.5), spin)
    wrapped = pace_plan(np.c_[plan[:, :3], np.full(8, 3.1)], np.array([0, 0, 1.0, -3.1]), 0.5)
    assert (np.abs(wrapped[:, 3]) > 3.0).all()  # headings interpolated across +-pi the short way
    for bad in (float("nan"), -0.1, 50.0):
        with pytest.raises(ConfigError, match="inference.pace_m"):
            PlannerConfig(pace_m=bad)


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


def test_novelty_score_is_the_capped_mean_distance_to_the_nearest_visited_position():
    rng = np.random.default_rng(3)
    plans, visited = rng.uniform(-4, 4, (5, 8, 2)), rng.uniform(-4, 4, (30, 2))
    ref = [np.mean([min(min(np.hypot(*(w - v)) for v in visited), 1.5) for w in plan]) for plan in plans]
    np.testing.assert_allclose(novelty_score(plans, visited, 1.5), ref, rtol=1e-12)
    assert novelty_score(plans, visited[:0], 1.5).tolist() == [1.5] * 5  # nothing visited: all novel
    line = np.stack([np.linspace(0.5, 4, 8), np.zeros(8)], 1)[None]
    assert novelty_score(line, np.array([[0.0, 0.0]]), 10.0)[0] == pytest.approx(np.linspace(0.5, 4, 8).mean())


def test_free_waypoints_exclude_those_near_behind_or_beyond_the_scan(wall_sdf):
    g = GuidanceConfig()  # d_min 0.5 m; the wall's face is at x = 2.0
    plans = np.array([[[1.0, 0.0], [1.4, 1.0], [1.7, 0.0], [3.2, 0.0], [0.0, 6.5], [-1.0, -2.0]]])
    free = free_waypoints(plans, wall_sdf, np.zeros(2), g)
    # free; free (0.6 m from the face); 0.3 m from it; behind the wall; outside the grid; free
    assert free.tolist() == [[True, True, False, False, False, True]]
    visited = np.array([[10.0, 10.0]])  # far from everything: each waypoint scores the cap
    assert novelty_score(plans, visited, 2.0, free)[0] == pytest.approx(2.0 * 3 / 6)


def _walk(k):
    """Observations of a UAV flying along +x at 0.5 m per step (the same scan and image)."""
    rng = np.random.default_rng(0)
    pts, img = rng.normal(0, 2, (64, 3)).astype(np.float32) + [3, 0, 0], rng.integers(0, 255, (24, 32), np.uint8)
    return {"points": pts, "image": img, "pose": np.array([0.5 * k, 0, 1.2, 1, 0, 0, 0], np.float32)}


def test_novelty_off_or_never_triggered_flies_the_usual_plans():
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    base = RecedingHorizonPlanner(policy, PlannerConfig())
    # a radius this small makes every plan novel enough: alternatives are never sampled
    quiet = RecedingHorizonPlanner(policy, PlannerConfig(novelty=NoveltyConfig(enabled=True, radius=1e-6, margin=0,
                                                                               skip_recent=1)))
    for k in range(6):
        np.testing.assert_array_equal(base.act(_walk(k)), quiet.act(_walk(k)))
    assert quiet.novelty_triggers == quiet.novelty_switches == 0 and len(quiet.visited) == 6
    assert len(base.visited) == 0  # off: nothing is remembered


def test_novelty_triggered_without_a_switch_flies_the_usual_plans(monkeypatch):
    """The alternatives draw from their own generator: sampling them and keeping the usual plan leaves
    every later usual plan as the paper's planner samples it."""
    import caveat.inference.planner as planner_module

    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    base = RecedingHorizonPlanner(policy, PlannerConfig())
    busy = RecedingHorizonPlanner(policy, PlannerConfig(novelty=NoveltyConfig(enabled=True, skip_recent=1,
                                                                              candidates=3)))
    monkeypatch.setattr(planner_module, "novelty_score", lambda xy, *a, **k: np.zeros(len(xy)))  # never better
    for k in range(6):
        np.testing.assert_array_equal(base.act(_walk(k)), busy.act(_walk(k)))
    assert busy.novelty_triggers == 4 and busy.novelty_switches == 0  # from step 2 on


def test_novelty_replaces_a_plan_leading_back_and_rolls_from_the_chosen_one(monkeypatch):
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    cfg = PlannerConfig(novelty=NoveltyConfig(enabled=True, candidates=3, skip_recent=2, radius=2.0, margin=0.25))
    planner = RecedingHorizonPlanner(policy, cfg)
    calls = []

    def fake(h, init=None, guidance=None, sampler="ddim", steps=10, generator=None, pose=None):
        # the usual sample turns back along -x over the visited track; the alternatives go sideways
        # (+y, 1 m) and onward (+x, 3 m), the latter farthest from every visited position
        calls.append(h.shape[0])
        x0 = float(pose[0, 0])
        t = torch.linspace(0.3, 2.4, 8)
        if h.shape[0] == 1:
            return torch.stack([x0 - t, torch.zeros(8), torch.full((8,), 1.2), torch.zeros(8)], -1)[None]
        side = torch.stack([torch.full((8,), x0), t / 2.4, torch.full((8,), 1.2), torch.zeros(8)], -1)
        onward = torch.stack([x0 + 1.25 * t, torch.zeros(8), torch.full((8,), 1.2), torch.zeros(8)], -1)
        return torch.stack([side, onward])

    monkeypatch.setattr(planner.policy, "sample_from_state", fake)
    plans = [planner.act(_walk(k)) for k in range(5)]
    # steps 0-2: no position older than skip_recent yet, so the usual (backward) plan is flown
    assert all(p[-1, 0] < 0.5 * k for k, p in enumerate(plans[:3])) and calls[:3] == [1, 1, 1]
    assert calls[3:] == [1, 2, 1, 2]  # then alternatives (candidates - 1 = 2) are sampled at every step
    assert planner.novelty_triggers == planner.novelty_switches == 2
    assert plans[3][-1, 0] == pytest.approx(1.5 + 3.0) and plans[4][-1, 0] == pytest.approx(2.0 + 3.0)
    np.testing.assert_array_equal(planner.prev[0].numpy(), plans[4])  # the next rolling init starts from it
    planner.reset(seed=4)
    assert len(planner.visited) == 0 and planner.novelty_switches == planner.novelty_triggers == 0
    state = planner.novelty_generator.get_state()
    planner.reset(seed=4)
    assert torch.equal(planner.novelty_generator.get_state(), state)  # reseeded with the trial's seed
    planner.reset(seed=2 ** 64 - 1)  # any seed torch accepts


def test_free_only_prefers_a_free_alternative_to_one_through_a_wall(monkeypatch):
    """A wall 2 m ahead (sensor frame) and a usual plan that turns back over the visited track: the
    alternative straight through the wall leads farthest from the track, the sideways one is free."""
    wall = np.concatenate([wall_points(2.0, 2.6), np.zeros((len(wall_points(2.0, 2.6)), 1))], 1).astype(np.float32)
    img = np.random.default_rng(0).integers(0, 255, (24, 32), np.uint8)

    def obs(k):
        return {"points": wall, "image": img, "pose": np.array([0.5 * k, 0, 1.2, 1, 0, 0, 0], np.float32)}

    def fake(h, init=None, guidance=None, sampler="ddim", steps=10, generator=None, pose=None):
        x0, t = float(pose[0, 0]), torch.linspace(0.3, 2.4, 8)
        z, zero = torch.full((8,), 1.2), torch.zeros(8)
        if h.shape[0] == 1:
            return torch.stack([x0 - t, zero, z, zero], -1)[None]
        through = torch.stack([x0 + 1.25 * t, zero, z, zero], -1)
        sideways = torch.stack([torch.full((8,), x0), -t, z, zero], -1)
        return torch.stack([through, sideways])

    torch.manual_seed(0)
    chosen = {}
    for free_only in (False, True):
        nov = NoveltyConfig(enabled=True, candidates=3, skip_recent=1, free_only=free_only)
        planner = RecedingHorizonPlanner(DiffusionPolicy(tiny_model()).eval(),
                                         PlannerConfig(guidance=GuidanceConfig(enabled=False), novelty=nov))
        monkeypatch.setattr(planner.policy, "sample_from_state", fake)
        plans = [planner.act(obs(k)) for k in range(4)]
        chosen[free_only] = plans[-1]
    assert chosen[False][-1, 0] == pytest.approx(1.5 + 3.0)  # through the wall
    assert chosen[True][-1, 1] == pytest.approx(-2.4) and chosen[True][-1, 0] == pytest.approx(1.5)  # sideways


def test_rolled_alternatives_keep_the_previous_plans_first_waypoints(monkeypatch):
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    cfg = PlannerConfig(guidance=GuidanceConfig(enabled=False),
                        novelty=NoveltyConfig(enabled=True, candidates=4, skip_recent=1, radius=50.0, margin=0.0,
                                              rolled=True))
    planner = RecedingHorizonPlanner(policy, cfg)
    inits = []
    real = planner.policy.sample_from_state

    def spy(h, init=None, **kw):
        inits.append(None if init is None else init.clone())
        return real(h, init=init, **kw)

    monkeypatch.setattr(planner.policy, "sample_from_state", spy)
    for k in range(3):
        planner.act(_walk(k))
    assert planner.novelty_triggers >= 1
    usual, alts = inits[-2], inits[-1]  # the last step: the usual sample, then its 3 alternatives
    assert alts.shape[0] == 3
    n = cfg.rolling.n_fixed  # every alternative keeps the rolled plan's first waypoints, then differs
    assert n >= 1
    torch.testing.assert_close(alts[:, :n], usual.expand(3, -1, -1)[:, :n])
    assert (alts[:, n:] - usual[:, n:]).abs().amax() > 1e-3


def test_novelty_settings_are_checked():
    for bad in ({"candidates": 1}, {"memory": 4, "skip_recent": 4}, {"radius": 0.0}, {"margin": 2.0},
                {"radius": float("nan")}):
        with pytest.raises(ConfigError, match="inference.novelty"):
            NoveltyConfig(**bad)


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


def test_escape_finds_the_loops_of_an_independent_reference():
    rng = np.random.default_rng(5)
    # a wandering track with loops: a random walk whose steps turn sharply and often reverse
    heading = np.cumsum(rng.normal(0, 1.4, 600))
    xy = np.cumsum(np.stack([np.cos(heading), np.sin(heading)], 1) * rng.uniform(0.1, 0.6, (600, 1)), axis=0)
    planner = RecedingHorizonPlanner(DiffusionPolicy(tiny_model()).eval(),
                                     PlannerConfig(escape=EscapeConfig(enabled=True, distance=6.0, move=1.5)))
    found = [t for t in range(len(xy)) if planner._looping(xy[t])]
    ref = _loop_reference(xy, 6.0, 1.5)
    assert found == ref and len(ref) >= 5  # the case has loops at all


def test_escape_off_or_never_looping_flies_the_usual_plans():
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    base = RecedingHorizonPlanner(policy, PlannerConfig())
    onward = RecedingHorizonPlanner(policy, PlannerConfig(escape=EscapeConfig(enabled=True, distance=2.0, move=1.0)))
    for k in range(10):  # 0.5 m per step straight ahead: every 2 m stretch ends 2 m from its start
        np.testing.assert_array_equal(base.act(_walk(k)), onward.act(_walk(k)))
    assert onward.escape_triggers == onward.escape_switches == 0 and len(onward.recent) == 10
    assert len(base.recent) == 0  # off: nothing is remembered


def test_escape_flies_away_from_a_loop_for_its_steps_then_judges_a_new_stretch(monkeypatch):
    torch.manual_seed(0)
    cfg = PlannerConfig(guidance=GuidanceConfig(enabled=False),
                        escape=EscapeConfig(enabled=True, distance=4.0, move=2.0, steps=2, candidates=3))
    planner = RecedingHorizonPlanner(DiffusionPolicy(tiny_model()).eval(), cfg)
    img = np.random.default_rng(0).integers(0, 255, (24, 32), np.uint8)
    pts = np.random.default_rng(1).normal(0, 2, (64, 3)).astype(np.float32) + [3, 0, 0]
    calls = []

    def fake(h, init=None, guidance=None, sampler="ddim", steps=10, generator=None, pose=None):
        # the usual sample shuttles back along x (the loop); the alternatives: one along the loop,
        # one out to +y, farthest from every remembered position
        calls.append((h.shape[0], init is None))
        x0, t = float(pose[0, 0]), torch.linspace(0.3, 2.4, 8)
        z, zero = torch.full((8,), 1.2), torch.zeros(8)
        usual = torch.stack([x0 - t / 2.4, zero, z, zero], -1)
        if h.shape[0] == 1:
            return usual[None]
        out = torch.stack([x0 + t, 1.25 * t, z, zero], -1)
        return torch.stack([usual, out])

    monkeypatch.setattr(planner.policy, "sample_from_state", fake)
    xs = [0.0, 1.0] * 6  # back and forth, 1 m per step
    plans = [planner.act({"points": pts, "image": img, "pose": np.array([x, 0, 1.2, 1, 0, 0, 0], np.float32)})
             for x in xs]
    # 4 m of path at step 4 ending where it began: a loop; again 4 steps after the restart (step 8)
    assert planner.escape_triggers == 2 and planner.escape_switches == 4
    escaping = [4, 5, 8, 9]
    assert [k for k, p in enumerate(plans) if p[-1, 1] > 1.0] == escaping  # the +y plan, at those steps only
    assert [n for n, _ in calls] == [1] * 4 + [1, 2] * 2 + [1] * 2 + [1, 2] * 2 + [1] * 2
    assert all(fresh for n, fresh in calls if n == 2)  # alternatives start from fresh noise
    planner.reset(seed=3)
    assert planner.escape_triggers == 0 and len(planner.recent) == 0 and planner.stretch == []
    state = planner.escape_generator.get_state()
    planner.reset(seed=3)
    assert torch.equal(planner.escape_generator.get_state(), state)


def test_escape_settings_are_checked():
    for bad in ({"distance": 2.0, "move": 2.0}, {"move": 0.0}, {"steps": 0}, {"candidates": 1}, {"memory": 0},
                {"radius": 0.0}, {"distance": float("inf")}):
        with pytest.raises(ConfigError, match="inference.escape"):
            EscapeConfig(**bad)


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
