"""caveat.models.diffusion against diffusers' schedulers (an independent reference), to the last bit."""

import pytest
import torch

from caveat.models.diffusion import BETA_SCHEDULES, DDIM, DDPM

diffusers = pytest.importorskip("diffusers")


def reference(schedule: str, steps: int):
    ddpm = diffusers.DDPMScheduler(num_train_timesteps=steps, beta_schedule=schedule, variance_type="fixed_small",
                                   clip_sample=True, prediction_type="epsilon")
    ddim = diffusers.DDIMScheduler(num_train_timesteps=steps, beta_schedule=schedule, clip_sample=True,
                                   prediction_type="epsilon", set_alpha_to_one=True, steps_offset=0)
    return ddpm, ddim


def fake_eps(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """A denoiser stand-in whose output depends on the sample and the step, with large values
    (so the clipping of the clean sample is exercised)."""
    return torch.tanh(3 * x + 0.01 * t.float()) * 1.5


@pytest.mark.parametrize("schedule", BETA_SCHEDULES)
@pytest.mark.parametrize("steps", [100, 37])
def test_schedule_and_forward_process_equal_diffusers(schedule, steps):
    ddpm, _ = reference(schedule, steps)
    ours = DDPM(steps, schedule)
    assert torch.equal(ours.betas, ddpm.betas) and torch.equal(ours.alphas_cumprod, ddpm.alphas_cumprod)
    g = torch.Generator().manual_seed(0)
    x0, noise = torch.rand(64, 8, 4, generator=g) * 2 - 1, torch.randn(64, 8, 4, generator=g)
    t = torch.randint(0, steps, (64,), generator=g)
    assert torch.equal(ours.add_noise(x0, noise, t), ddpm.add_noise(x0, noise, t))


@pytest.mark.parametrize("schedule", BETA_SCHEDULES)
@pytest.mark.parametrize("n", [1, 3, 10, 16, 100])
def test_ddim_chains_equal_diffusers(schedule, n):
    _, ref = reference(schedule, 100)
    ours = DDIM(100, schedule)
    ref.set_timesteps(n)
    ours.set_timesteps(n)
    assert torch.equal(ours.timesteps, ref.timesteps)
    x = y = torch.randn(5, 8, 4, generator=torch.Generator().manual_seed(n))
    for t in ours.timesteps:
        x = ours.step(fake_eps(x, t), t, x).prev_sample
        y = ref.step(fake_eps(y, t), t, y).prev_sample
        assert torch.equal(x, y), int(t)
    assert x.abs().max() <= 1.0 + 1e-6  # the last step lands on the clipped clean sample


@pytest.mark.parametrize("schedule", BETA_SCHEDULES)
def test_ddpm_chains_equal_diffusers_with_the_same_generator(schedule):
    ref, _ = reference(schedule, 100)
    ours = DDPM(100, schedule)
    ref.set_timesteps(100)
    ours.set_timesteps(100)
    assert torch.equal(ours.timesteps, ref.timesteps)
    ga, gb = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    x = y = torch.randn(5, 8, 4, generator=torch.Generator().manual_seed(1))
    for t in ours.timesteps:
        x = ours.step(fake_eps(x, t), t, x, generator=ga).prev_sample
        y = ref.step(fake_eps(y, t), t, y, generator=gb).prev_sample
        assert torch.equal(x, y), int(t)
    assert torch.equal(ga.get_state(), gb.get_state())  # the same noise draws, in the same order


def test_bad_use_is_refused():
    with pytest.raises(ValueError, match="beta schedule must be one of"):
        DDIM(100, "cosine")
    with pytest.raises(ValueError, match=r"sampling steps must be in \[1, 100\]"):
        DDIM(100).set_timesteps(101)
    with pytest.raises(RuntimeError, match="set_timesteps"):
        DDPM(100).step(torch.zeros(1, 8, 4), 99, torch.zeros(1, 8, 4))
