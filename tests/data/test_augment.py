import numpy as np
import pytest
import torch
from scipy import ndimage

from caveat.config import AugmentConfig, AugOp
from caveat.data.augment import ORDER, augment, fixed, gaussian_blur, main, motion_blur, radial_distortion


def only(name: str, strength: float, p: float = 1.0) -> AugmentConfig:
    cfg = AugmentConfig(enabled=True, **{n: AugOp(0.0, 0.0) for n in ORDER})
    setattr(cfg, name, AugOp(strength, p))
    return cfg


def images(b=6, h=40, w=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    smooth = torch.nn.functional.avg_pool2d(torch.rand(b, 1, h, w, generator=g), 5, 1, 2)[:, 0]
    return (40 + 170 * smooth).round().to(torch.uint8)


@pytest.mark.parametrize("name", ORDER)
def test_every_augmentation_is_the_identity_at_strength_zero_or_probability_zero(name):
    x = images()
    g = torch.Generator().manual_seed(1)
    assert torch.equal(augment(x, only(name, 0.0), g), x)
    assert torch.equal(augment(x, only(name, 0.5 if name != "motion_blur" else 5.0, p=0.0), g), x)
    assert torch.equal(fixed(x[0], name, 0.0), x[0].float())
    assert torch.equal(augment(x, AugmentConfig(enabled=False), g), x)


@pytest.mark.parametrize("name", ORDER)
def test_augmentations_change_images_keep_shape_dtype_and_are_seeded(name):
    x = images(b=8).reshape(2, 4, 40, 64)  # any leading shape
    cfg = only(name, {"gaussian_blur": 2.0, "motion_blur": 9.0}.get(name, 0.3))
    a = augment(x, cfg, torch.Generator().manual_seed(3))
    b = augment(x, cfg, torch.Generator().manual_seed(3))
    assert a.shape == x.shape and a.dtype == torch.uint8 and torch.equal(a, b)
    changed = (a != x).flatten(2).any(-1).flatten()
    assert changed.sum() >= 6  # p = 1: nearly every image (a strength drawn near 0 may round away)
    c = augment(x, only(name, cfg.__dict__[name].strength, p=0.5), torch.Generator().manual_seed(4))
    untouched = ~(c != x).flatten(2).any(-1).flatten()
    assert 0 < untouched.sum() < 8  # p = 0.5: some images are left bit for bit


def test_brightness_contrast_and_noise_have_the_specified_magnitudes():
    x = torch.full((1, 50, 50), 100.0)
    x[:, :, 25:] = 140.0
    assert fixed(x[0], "brightness", 0.1).mean().item() == pytest.approx(120.0 + 25.5)
    assert fixed(x[0], "contrast", 0.5).std().item() == pytest.approx(1.5 * x[0].std().item(), rel=1e-5)
    d = fixed(x[0], "noise", 0.05) - x[0]
    assert d.std().item() == pytest.approx(0.05 * 255, rel=0.05) and abs(d.mean().item()) < 0.5


def test_gaussian_blur_matches_scipy_and_motion_blur_follows_its_direction():
    x = images(b=2).float()
    ours = gaussian_blur(x, torch.tensor([1.0, 2.0]))
    for i, sigma in enumerate((1.0, 2.0)):
        ref = ndimage.gaussian_filter(x[i].numpy().astype(np.float64), sigma, mode="mirror", truncate=3 * 2 / sigma)
        np.testing.assert_allclose(ours[i].numpy(), ref, atol=0.05)
    stripes_x = torch.zeros(1, 30, 40)
    stripes_x[:, :, ::4] = 255.0  # varies along x
    stripes_y = stripes_x.transpose(1, 2).contiguous()[:, :30, :30]  # varies along y
    along = motion_blur(stripes_x, torch.tensor([8.0]), torch.tensor([0.0]))
    assert along[0, :, 8:-8].std() < 0.3 * stripes_x.std()  # smeared
    across = motion_blur(stripes_y, torch.tensor([8.0]), torch.tensor([0.0]))
    torch.testing.assert_close(across, stripes_y, atol=1e-3, rtol=0)  # a horizontal streak keeps rows


def test_radial_distortion_keeps_the_centre_and_moves_the_corners():
    h, w = 41, 61
    x = torch.zeros(1, h, w)
    x[0, :, ::6] = 255.0
    y = radial_distortion(x, torch.tensor([-0.3]))
    assert abs(y[0, h // 2, w // 2] - x[0, h // 2, w // 2]) < 1e-2
    torch.testing.assert_close(y[0, h // 2, w // 2 - 3:w // 2 + 4], x[0, h // 2, w // 2 - 3:w // 2 + 4], atol=0.5,
                               rtol=0)  # within 1/500 of the range next to the centre
    assert (y[0, :4] - x[0, :4]).abs().mean() > 20  # the border rows are resampled
    torch.testing.assert_close(radial_distortion(x, torch.tensor([0.0])), x, atol=1e-3, rtol=0)


def test_grid_image_is_written(tmp_path):
    from PIL import Image

    from tests.train.fixtures import write_synthetic

    demo = write_synthetic(tmp_path / "d.h5")
    out = tmp_path / "grid.png"
    assert main([str(demo), "--out", str(out), "--levels", "3"]) == 0
    img = np.asarray(Image.open(out))
    assert img.shape == (len(ORDER) * (24 + 4), 90 + 4 * (32 + 4))
