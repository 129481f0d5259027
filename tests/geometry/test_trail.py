"""Trail memory (caveat/geometry/trail.py): past positions in the current pose's frame, built the same
way in training (SegmentDataset) and in flight (the planner), read by a zero-initialised encoder."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from caveat.config import GuidanceConfig, PlannerConfig
from caveat.data.dataset import SegmentDataset, collate, list_episodes, naive_windows
from caveat.data.format import read_episodes
from caveat.errors import ConfigError
from caveat.geometry.trail import trail_at
from caveat.geometry.transforms import quat_to_yaw
from caveat.inference.receding_horizon import RecedingHorizonPlanner
from caveat.models.policy import DiffusionPolicy
from tests.train.fixtures import tiny_model, write_synthetic


def yaw_pose(x, y, z, yaw):
    return [x, y, z, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def reference_trail(poses, t, count, stride):
    """One step's trail, point by point, with the geometry module's yaw."""
    px, py, pz = poses[t][:3]
    yaw = quat_to_yaw(poses[t][3:7])
    rows, valid = [], []
    for j in range(1, count + 1):
        s = t - j * stride
        if s < 0:
            rows.append([0.0] * 4)
            valid.append(False)
            continue
        dx, dy, dz = poses[s][0] - px, poses[s][1] - py, poses[s][2] - pz
        rows.append([math.cos(yaw) * dx + math.sin(yaw) * dy, -math.sin(yaw) * dx + math.cos(yaw) * dy, dz,
                     j / count])
        valid.append(True)
    return np.array(rows), np.array(valid)


def test_trail_at_matches_a_point_by_point_reference():
    rng = np.random.default_rng(0)
    poses = np.array([yaw_pose(*rng.normal(0, 3, 3), rng.uniform(-math.pi, math.pi)) for _ in range(30)])
    steps = [0, 1, 4, 5, 17, 29]
    trail, valid = trail_at(poses, steps, count=5, stride=3)
    assert trail.shape == (6, 5, 4) and trail.dtype == np.float32 and valid.shape == (6, 5)
    for k, t in enumerate(steps):
        ref, ok = reference_trail(poses, t, 5, 3)
        np.testing.assert_array_equal(valid[k], ok)
        np.testing.assert_allclose(trail[k], ref, atol=1e-5)
    assert valid[0].sum() == 0 and valid[3].sum() == 1 and valid[5].all()


def test_trail_is_seen_from_the_current_heading():
    # facing +y (yaw 90 deg) after flying 2 m along +y, 0.5 m up: the old position lies 2 m behind, 0.5 m below
    poses = np.array([yaw_pose(1.0, -2.0, 1.0, 0.0), yaw_pose(1.0, 0.0, 1.5, math.pi / 2)])
    trail, valid = trail_at(poses, [1], count=2, stride=1)
    np.testing.assert_allclose(trail[0, 0], [-2.0, 0.0, -0.5, 0.5], atol=1e-6)
    assert valid[0].tolist() == [True, False] and not trail[0, 1].any()
    with pytest.raises(ValueError, match="steps must lie in"):
        trail_at(poses, [2], count=2, stride=1)
    with pytest.raises(ValueError, match="count >= 1 and stride >= 1"):
        trail_at(poses, [1], count=2, stride=0)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("trail") / "demo.h5", lengths=(40, 13))


def test_segments_carry_each_windows_trail(demo):
    eps = list_episodes([str(demo)])
    ds = SegmentDataset(eps, window=5, horizon=8, k=4, trail=6, trail_stride=3)
    poses = {e.name: read_episodes(demo)[i].pose for i, e in enumerate(eps)}
    checked = 0
    for i, (e, t0) in enumerate(ds.chunks):
        item, ep = ds[i], eps[e]
        assert item["trail"].shape == (4, 6, 4) and item["trail_valid"].shape == (4, 6)
        for j in range(4):
            t = t0 + j
            if t >= ep.length:  # no window there: nothing to read
                assert not item["trail_valid"][j].any() and not item["trail"][j].any()
                continue
            ref, ok = trail_at(poses[ep.name], [t], 6, 3)
            np.testing.assert_array_equal(item["trail_valid"][j], ok[0])
            np.testing.assert_allclose(item["trail"][j], ref[0], atol=1e-6)
            checked += 1
    assert checked >= 40  # reaching back over earlier chunks of the 40-step episode
    naive = naive_windows(collate([ds[3]]), 5)  # one segment per window keeps each window's trail
    assert naive["trail"].shape == (4, 1, 6, 4)
    torch.testing.assert_close(naive["trail"][2, 0], torch.from_numpy(ds[3]["trail"][2]))
    assert "trail" not in SegmentDataset(eps, window=5, k=4)[0]  # no trail asked: none read


def trail_model(**kw):
    return dataclasses.replace(tiny_model(), trail=6, trail_stride=3, **kw)


def test_the_trail_starts_silent_then_learns(demo):
    batch = collate([SegmentDataset(list_episodes([str(demo)]), 33, 8, 4, 6, 3)[i] for i in (0, 2)])
    torch.manual_seed(0)
    plain = DiffusionPolicy(tiny_model())
    torch.manual_seed(0)
    with_trail = DiffusionPolicy(trail_model())
    for p in (plain, with_trail):
        p.fit_normalizer(batch["actions"].flatten(0, 1), batch["pose"][:, -4:].flatten(0, 1))
    torch.testing.assert_close(with_trail.condition(batch), plain.condition(batch))  # zero output at first
    opt = torch.optim.Adam(with_trail.parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(0)
    for _ in range(5):
        opt.zero_grad()
        with_trail.loss(batch, generator=gen).backward()
        opt.step()
    moved = {**batch, "trail": batch["trail"] + torch.tensor([1.0, -2.0, 0.0, 0.0])}
    delta = (with_trail.condition(moved) - with_trail.condition(batch)).abs().max()
    assert delta > 1e-3  # the state now depends on where the UAV has been
    with pytest.raises(ValueError, match="reads a trail"):
        with_trail.condition({k: v for k, v in batch.items() if not k.startswith("trail")})


def test_planner_reads_the_trail_training_reads(demo, monkeypatch):
    ep = read_episodes(demo)[0]
    policy = DiffusionPolicy(trail_model()).eval()
    policy.fit_normalizer(torch.from_numpy(ep.actions[:8][None]).repeat(4, 1, 1), torch.from_numpy(ep.pose[:4]))
    seen = []
    real = DiffusionPolicy.with_trail

    def spy(self, h, trail, valid):
        seen.append((trail.numpy().copy(), valid.numpy().copy()))
        return real(self, h, trail, valid)

    monkeypatch.setattr(DiffusionPolicy, "with_trail", spy)
    planner = RecedingHorizonPlanner(policy, PlannerConfig(guidance=GuidanceConfig(enabled=False)))
    for _ in range(2):  # the second episode starts from an empty trail again
        planner.reset(seed=0)
        seen.clear()
        for t in range(25):
            planner.act({"points": ep.points[t], "image": ep.image[t], "pose": ep.pose[t]})
        ref, ok = trail_at(ep.pose, np.arange(25), 6, 3)
        assert len(seen) == 25 and len(planner.poses) == 6 * 3 + 1  # only what the trail reaches is kept
        np.testing.assert_array_equal(np.stack([v[0] for _, v in seen]), ok)
        np.testing.assert_allclose(np.stack([tr[0] for tr, _ in seen]), ref, atol=1e-5)


def test_a_corrupt_pose_only_the_trail_reaches_is_named(tmp_path):
    import h5py

    from caveat.data.format import DemoFormatError, write_file
    from tests.train.fixtures import synthetic_episode

    path = tmp_path / "corrupt.h5"
    write_file(path, {0: lambda: synthetic_episode(30, 0)}, {"env_family": "synthetic", "config": ""})
    eps = list_episodes([str(path)])
    with h5py.File(path, "r+") as f:  # damaged after writing (the writer refuses NaN)
        f["data"][eps[0].name]["obs/pose"][2, 0] = np.nan  # before the window at step 8 (4 .. 11), on its trail
    chunk = SegmentDataset(eps, window=5, k=4).chunks.index((0, 8))
    assert np.isfinite(SegmentDataset(eps, window=5, k=4)[chunk]["pose"]).all()  # no trail: nothing to see
    with pytest.raises(DemoFormatError, match="trail contains NaN"):
        SegmentDataset(eps, window=5, k=4, trail=6, trail_stride=3)[chunk]


def test_a_masked_trail_flies_as_one_that_never_holds_a_point(demo):
    """``inference.trail_masked``: every step's trail is as at an episode's first step. Reference: a
    planner whose pose memory is emptied before each step, so its trail never holds a valid point."""
    ep = read_episodes(demo)[0]
    torch.manual_seed(0)
    policy = DiffusionPolicy(trail_model()).eval()
    policy.fit_normalizer(torch.from_numpy(ep.actions[:8][None]).repeat(4, 1, 1), torch.from_numpy(ep.pose[:4]))
    torch.nn.init.normal_(policy.trail_encoder.proj.weight, std=0.5)  # as if trained: the trail moves the plans
    cfg = PlannerConfig(guidance=GuidanceConfig(enabled=False))
    masked = RecedingHorizonPlanner(policy, dataclasses.replace(cfg, trail_masked=True))
    reference, reading = RecedingHorizonPlanner(policy, cfg), RecedingHorizonPlanner(policy, cfg)
    for p in (masked, reference, reading):
        p.reset(seed=0)
    gap = 0.0
    for t in range(12):
        obs = {"points": ep.points[t], "image": ep.image[t], "pose": ep.pose[t]}
        reference.poses.clear()
        plan = masked.act(obs)
        np.testing.assert_allclose(plan, reference.act(obs), atol=1e-6)
        gap = max(gap, float(np.abs(plan - reading.act(obs)).max()))
    assert gap > 1e-3  # a trail that holds points would have flown otherwise
    with pytest.raises(ConfigError, match="trail_masked"):
        RecedingHorizonPlanner(DiffusionPolicy(tiny_model()), dataclasses.replace(cfg, trail_masked=True))
