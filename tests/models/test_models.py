import numpy as np
import pytest
import torch

from caveat.data.dataset import collate, naive_windows
from caveat.models.diffusion import make_betas
from caveat.models.encoders import ImageEncoder, PointEncoder
from caveat.models.policy import DiffusionPolicy
from caveat.models.unet import ConditionalUnet1D
from tests.train.fixtures import tiny_model


def test_point_encoder_shape_and_permutation_invariance():
    torch.manual_seed(0)
    enc = PointEncoder([16, 32], 48)
    x = torch.randn(3, 100, 3)
    y = enc(x)
    assert y.shape == (3, 48)
    perm = torch.randperm(100)
    torch.testing.assert_close(enc(x[:, perm]), y)
    assert not torch.allclose(enc(x * 2), y)


def test_image_encoder_and_unet_shapes():
    enc = ImageEncoder([4, 8, 8], 40, pool=8)
    assert enc(torch.randn(2, 1, 100, 160)).shape == (2, 40)
    unet = ConditionalUnet1D(4, 32, [32, 64, 128])
    out = unet(torch.randn(5, 8, 4), torch.randint(0, 100, (5,)), torch.randn(5, 32))
    assert out.shape == (5, 8, 4)
    with pytest.raises(ValueError, match="divisible"):
        unet(torch.randn(1, 6, 4), torch.zeros(1, dtype=torch.long), torch.randn(1, 32))


def test_scheduler_settings_are_the_papers():
    p = DiffusionPolicy(tiny_model())
    assert p.ddpm.train_steps == p.ddim.train_steps == 100
    assert torch.equal(p.ddpm.betas, make_betas("squaredcos_cap_v2", 100))  # the squared-cosine schedule
    assert p.ddpm.betas[-1] == pytest.approx(0.999) and 0.999 < p.ddpm.alphas_cumprod[0] < 1
    p.ddim.set_timesteps(10)
    assert p.ddim.timesteps.tolist() == [90, 80, 70, 60, 50, 40, 30, 20, 10, 0]
    # epsilon prediction with clipped clean samples: given the true noise, DDIM's last step (to alpha-bar
    # 1) returns the clean sample; one outside [-1, 1] comes back clipped
    x0 = torch.tensor([[0.3, -0.7, 2.0, -3.0]]).expand(8, 4)[None]
    noise = torch.randn(1, 8, 4, generator=torch.Generator().manual_seed(0))
    xt = p.ddim.add_noise(x0, noise, torch.tensor([0]))
    torch.testing.assert_close(p.ddim.step(noise, torch.tensor(0), xt).prev_sample, x0.clamp(-1, 1))


def segment_batch(policy, s=2, k=5, n=32, hw=(24, 32), seed=0):
    g = torch.Generator().manual_seed(seed)
    w = policy.cfg.window
    length = w - 1 + k
    valid = torch.ones(s, length, dtype=torch.bool)
    valid[0, :7] = False  # the first segment starts 7 steps before its episode
    wv = torch.ones(s, k, dtype=torch.bool)
    wv[1, -2:] = False  # the second ends with two incomplete plans
    return {"points": torch.randn(s, length, n, 3, generator=g),
            "image": torch.randint(0, 255, (s, length, *hw), generator=g, dtype=torch.uint8),
            "pose": torch.randn(s, length, 7, generator=g), "obs_valid": valid,
            "actions": torch.randn(s, k, 8, 4, generator=g), "window_valid": wv}


def test_shared_encoding_equals_per_window_encoding():
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model())
    batch = segment_batch(policy)
    naive = naive_windows(batch, policy.cfg.window)
    n_valid = int(batch["window_valid"].sum())
    noise = torch.randn(n_valid, 8, 4)
    ts = torch.randint(0, 100, (n_valid,))
    shared = policy.loss(batch, noise=noise, timesteps=ts)
    per_window = policy.loss(naive, noise=noise, timesteps=ts)
    torch.testing.assert_close(shared, per_window, atol=1e-5, rtol=1e-5)
    h1 = policy.condition(batch)[batch["window_valid"].reshape(-1)]
    h2 = policy.condition(naive)[naive["window_valid"].reshape(-1)]
    torch.testing.assert_close(h1, h2, atol=1e-5, rtol=1e-5)


def test_sampler_takes_an_initial_plan_and_a_guidance_callback():
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    h = torch.randn(3, policy.cfg.h_dim)
    calls = []

    def guide(x, i, n):
        calls.append((i, n))
        return x.clamp(-0.5, 0.5)

    plan = policy.sample_from_state(h, init=torch.zeros(3, 8, 4), guidance=guide, steps=10)
    assert plan.shape == (3, 8, 4) and calls == [(i, 10) for i in range(10)]
    x = policy.normalizer.normalize(plan)
    assert x.abs().max() <= 0.5 + 1e-6  # the callback's change is what comes out
    a = policy.sample_from_state(h, init=torch.zeros(3, 8, 4), steps=10)
    b = policy.sample_from_state(h, init=torch.zeros(3, 8, 4), steps=10)
    torch.testing.assert_close(a, b)  # DDIM (eta 0) is deterministic given the initial plan
    ddpm = policy.sample_from_state(h, sampler="ddpm", generator=torch.Generator().manual_seed(1))
    assert ddpm.shape == (3, 8, 4) and torch.isfinite(ddpm).all()
    with pytest.raises(ValueError):
        policy.sample_from_state(h, init=torch.zeros(2, 8, 4))


def test_normalizer_round_trip():
    policy = DiffusionPolicy(tiny_model())
    a = torch.tensor(np.random.default_rng(0).normal(size=(100, 4)) * [3, 2, 0.2, 1], dtype=torch.float32)
    a[:, 2] = 1.2  # a constant dimension gets a tiny range instead of a division by zero
    policy.normalizer.fit(a)
    x = policy.normalizer.normalize(a)
    assert x[:, [0, 1, 3]].min() >= -1 - 1e-6 and x[:, [0, 1, 3]].max() <= 1 + 1e-6
    torch.testing.assert_close(policy.normalizer.unnormalize(x), a, atol=1e-5, rtol=1e-5)


def test_collate_stacks_segments():
    items = [{"a": np.zeros((2, 3), np.float32), "m": np.ones(2, bool)} for _ in range(4)]
    out = collate(items)
    assert out["a"].shape == (4, 2, 3) and out["m"].dtype == torch.bool


def test_traced_inference_gives_the_eager_samples():
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    h = torch.randn(2, policy.cfg.h_dim)
    init = torch.randn(2, 8, 4)
    eager = policy.sample_from_state(h, init=init)
    policy.optimize_for_inference()
    fast = policy.sample_from_state(h, init=init)
    torch.testing.assert_close(fast, eager, atol=1e-5, rtol=1e-5)
    policy.train()
    assert policy._traced is None  # weights may change: traces are dropped


def _pose(x, y, z, yaw):
    return torch.tensor([[x, y, z, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]], dtype=torch.float64)


def test_local_action_frame_round_trip_and_values():
    from caveat.models.policy import to_local, to_odometry

    pose = _pose(1.0, 2.0, 1.2, np.pi / 2)
    plan = torch.tensor([[[1.0, 3.0, 1.5, np.pi / 2 + 0.3], [0.0, 2.0, 1.2, -np.pi + 0.1]]], dtype=torch.float64)
    local = to_local(plan, pose)
    # heading +y: 1 m along +y is 1 m forward, 1 m along -x is 1 m to the left; yaw offsets wrap to (-pi, pi]
    torch.testing.assert_close(local[0, 0], torch.tensor([1.0, 0.0, 0.3, 0.3], dtype=torch.float64))
    torch.testing.assert_close(local[0, 1], torch.tensor([0.0, 1.0, 0.0, np.pi / 2 + 0.1], dtype=torch.float64))
    g = torch.Generator().manual_seed(0)
    plans = torch.randn(16, 8, 4, generator=g, dtype=torch.float64) * 3
    plans[..., 3] = (torch.rand(16, 8, generator=g, dtype=torch.float64) * 2 - 1) * np.pi
    poses = torch.cat([_pose(*torch.randn(3, generator=g).tolist(), float(y)) for y in torch.rand(16) * 6 - 3])
    torch.testing.assert_close(to_odometry(to_local(plans, poses), poses), plans)


def test_local_frame_policy_returns_odometry_plans_that_move_with_the_pose():
    from omegaconf import OmegaConf

    cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(type(tiny_model())), OmegaConf.structured(
        tiny_model()), {"action_frame": "local"}))
    torch.manual_seed(0)
    policy = DiffusionPolicy(cfg).eval()
    plans = torch.randn(50, 8, 4) * 4
    poses = torch.cat([_pose(*(torch.randn(3) * 4).tolist(), float(y)) for y in torch.rand(50) * 6 - 3]).float()
    policy.fit_normalizer(plans, poses)
    assert policy.normalizer.normalize(policy.plan_to_model(plans, poses)).abs().max() <= 1 + 1e-5
    h = torch.randn(1, cfg.h_dim)
    with pytest.raises(ValueError, match="needs the current pose"):
        policy.sample_from_state(h, init=torch.zeros(1, 8, 4))
    a = policy.sample_from_state(h, init=torch.zeros(1, 8, 4), pose=_pose(0.0, 0.0, 1.0, 0.0).float())
    b = policy.sample_from_state(h, init=torch.zeros(1, 8, 4), pose=_pose(3.0, -2.0, 1.5, 0.0).float())
    torch.testing.assert_close(b - a, torch.tensor([3.0, -2.0, 0.5, 0.0]).expand(1, 8, 4), atol=1e-5, rtol=0)
    c = policy.sample_from_state(h, init=torch.zeros(1, 8, 4), pose=_pose(0.0, 0.0, 1.0, np.pi / 2).float())
    torch.testing.assert_close(c[..., 0], -a[..., 1], atol=1e-5, rtol=0)  # turned by 90 degrees
    torch.testing.assert_close(c[..., 1], a[..., 0], atol=1e-5, rtol=0)
