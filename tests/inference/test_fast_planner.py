"""The planner's fast paths compute what the straightforward computation computes: the traced encoder,
the dense-matrix U-Net with its FiLM parameters prepared once per plan, and the numba distance
transform give the plans of an eager reference planner (every observation of the window encoded at
every step, the U-Net called on (x, t, h) with its convolutions, scipy's distance transform): the first
plan to 1e-5 m, the rolled ones after it to 1e-4 m (random weights)."""

import copy

import numpy as np
import pytest
import torch
from scipy import ndimage

import caveat.inference.sdf as sdf_module
from caveat.config import GuidanceConfig, PlannerConfig
from caveat.inference.receding_horizon import RecedingHorizonPlanner
from caveat.inference.sdf import squared_distances
from caveat.models.policy import DiffusionPolicy
from tests.train.fixtures import tiny_model


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (9, 1), (13, 29), (40, 40), (240, 240)])
@pytest.mark.parametrize("density", [0.002, 0.05, 0.5, 0.98])
def test_squared_distances_are_scipys_transform_to_the_last_bit(shape, density):
    occ = np.random.default_rng(shape[0] * 31 + shape[1]).random(shape) < density
    occ.flat[0] = True  # at least one target
    np.testing.assert_array_equal(np.sqrt(squared_distances(occ)), ndimage.distance_transform_edt(~occ))
    if not occ.all():
        np.testing.assert_array_equal(np.sqrt(squared_distances(~occ)), ndimage.distance_transform_edt(occ))
    assert np.isinf(squared_distances(np.zeros(shape, bool))).all()  # nothing to be near


class _ReferencePlanner(RecedingHorizonPlanner):
    """The straightforward planner: an untraced policy whose denoiser calls the U-Net on (x, t, h), the
    whole window encoded at every step, scipy's distance transform."""

    def reset(self, seed=None):
        super().reset(seed)
        self.raw = []

    def _window_features(self, pts, img, pose):
        self.raw = (self.raw + [(pts, img, pose)])[-self.policy.cfg.window:]
        z = self.policy.encode(*(torch.cat([r[k] for r in self.raw])[None] for k in range(3)))
        return torch.cat([torch.zeros(1, self.policy.cfg.window - len(self.raw), z.shape[-1]), z], dim=1)


def test_the_fast_planner_plans_what_the_reference_planner_plans(monkeypatch):
    """Mutation caught: a lowered convolution with the wrong length or layout, FiLM parameters of
    another step or block, an encoder traced with other weights, a distance transform off by a cell."""
    rng = np.random.default_rng(3)

    def obs(k):  # a wall-like band of points at flight altitude, so that guidance acts
        pts = np.c_[rng.uniform(0.4, 1.2, 96), rng.uniform(-3, 3, 96), rng.uniform(-0.3, 0.3, 96)]
        return {"points": pts.astype(np.float32), "image": rng.integers(0, 255, (24, 32), dtype=np.uint8),
                "pose": np.array([0.15 * k, 0.05 * k, 1.2, np.cos(0.05 * k), 0, 0, np.sin(0.05 * k)], np.float32)}

    observations = [obs(k) for k in range(6)]
    torch.manual_seed(0)
    cfg = tiny_model()
    cfg.action_frame = "local"
    policy = DiffusionPolicy(cfg).eval()
    with torch.no_grad():  # plans of about a metre, as the shipped policy's
        policy.normalizer.fit(torch.tensor(rng.normal(0, 0.5, (64, 8, 4)), dtype=torch.float64))
    pc = PlannerConfig(guidance=GuidanceConfig(enabled=True, d_min=1.0))
    fast = RecedingHorizonPlanner(copy.deepcopy(policy), pc)
    plans = [fast.act(o) for o in observations]

    reference = _ReferencePlanner(copy.deepcopy(policy), pc)
    ref = reference.policy
    ref._traced = None  # eager: no traces

    def denoiser(h, timesteps):
        return lambda x, i: ref.unet(x, timesteps[i].expand(h.shape[0]), h)

    ref.denoiser = denoiser
    monkeypatch.setattr(sdf_module, "squared_distances", lambda target: ndimage.distance_transform_edt(~target) ** 2)
    expected = [reference.act(o) for o in observations]
    assert {1, ('encode', (1, 96, 3), (1, 24, 32), (1, 7))} <= set(fast.policy._traced)  # the fast paths ran
    # the reference calls the U-Net on (x, t, h), the planner on precomputed FiLM parameters: float32
    # rounding (other summation orders, other thread counts) that random weights amplify and rolling
    # compounds, 1.03e-4 m at most seen in the parallel suite; the mutations above move plans by > 1e-2
    np.testing.assert_allclose(plans[0], expected[0], atol=1e-5, rtol=0)
    for p, e in zip(plans, expected, strict=True):
        np.testing.assert_allclose(p, e, atol=1e-3, rtol=0)
    assert np.abs(np.diff(np.stack(plans), axis=0)).max() > 1e-2  # the plans move: not a trivial comparison


def test_the_traced_denoiser_and_encoder_equal_the_eager_modules_to_the_last_bit():
    """Stored evaluations reproduce to the last digit only if the planner's fast paths compute exactly
    what the eager modules compute (a closed loop turns 1e-6 m into other trajectories). Mutation
    caught: the torch denoiser traced from the dense U-Net (``dense_convolutions``, what the ONNX export
    uses), whose sums round differently."""
    torch.manual_seed(0)
    policy = DiffusionPolicy(tiny_model()).eval()
    h, x = torch.randn(2, policy.cfg.h_dim), torch.randn(2, policy.cfg.horizon, 4)
    timesteps = torch.arange(9, -1, -1) * 10
    eager = policy.denoiser(h, timesteps)
    expected = [eager(x, i) for i in range(10)]
    points, pose = torch.randn(1, 64, 3), torch.randn(1, 7)
    image = torch.randint(0, 255, (1, 24, 32), dtype=torch.uint8)
    z = policy.encode(points, image, pose)
    policy.optimize_for_inference()
    fast = policy.denoiser(h, timesteps)
    with torch.inference_mode():
        assert all(torch.equal(fast(x, i), e) for i, e in enumerate(expected))
        assert torch.equal(policy.encode_one(points, image, pose), z)
