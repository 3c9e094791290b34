"""Motion blur, shot noise and mb+sn against imagecorruptions 1.1.2 and Poisson statistics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from swarmgen.corrupt import apply, corrupt_view, get, view_rng
from swarmgen.corrupt.blur import MOTION_BLUR, line_blur
from swarmgen.corrupt.noise import SHOT_NOISE, poisson_counts, shot_noise


def card(h=120, w=160) -> np.ndarray:
    """Smooth gradients with hard edges and a bright square (real-image-like structure)."""
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.stack([xx * 255.0 / w, yy * 255.0 / h, 128 + 100 * np.sin(xx / 9.0) * np.cos(yy / 13.0)], -1)
    img[20:50, 30:70] = (250, 240, 30)
    img[(xx // 20 + yy // 20) % 2 == 0] *= 0.6
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("severity", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("angle", [-45.0, -31.7, -3.2, 0.0, 12.9, 44.99])
def test_motion_blur_matches_imagecorruptions_at_equal_angle(severity, angle):
    """Tolerance: the reference returns float64 (clipped, not rounded); ours accumulates
    in float32 (error < 1e-3) and is stored rounded, so |ours - ref| <= 0.5 + 1e-3."""
    from imagecorruptions.corruptions import _motion_blur

    img = card()
    radius, sigma = MOTION_BLUR[severity - 1]
    ref = np.clip(_motion_blur(img, radius, sigma, angle), 0, 255)
    ours = line_blur(img, radius, sigma, angle)
    assert np.abs(ours - ref).max() < 1e-3
    rng = np.random.default_rng(0)
    out, params = apply("mb", img, severity, rng)
    ref2 = np.clip(_motion_blur(img, radius, sigma, params["angle"]), 0, 255)
    assert -45 <= params["angle"] <= 45
    assert np.abs(out.astype(float) - ref2).max() <= 0.5 + 1e-3


def test_motion_blur_blurs_along_the_angle():
    """A single bright pixel smears into a line at the drawn angle (rows go down, so a
    positive angle smears up and to the left of the source)."""
    img = np.zeros((64, 64, 3), np.uint8)
    img[32, 32] = 255
    out = line_blur(img, 10, 3, 30.0)[..., 0]
    ys, xs = np.nonzero(out > 1e-3)
    assert (ys <= 32).all() and (xs <= 32).all()
    slope = np.polyfit(32 - xs, 32 - ys, 1)[0]
    assert abs(np.degrees(np.arctan(slope)) - 30.0) < 4.0


@pytest.mark.parametrize("c", SHOT_NOISE)
def test_poisson_sampler_mean_and_variance_per_level(c):
    """For every 8-bit value v the counts are Poisson(v/255*c): mean and variance equal
    lambda within 5 standard errors (n = 4000 samples per value)."""
    n = 4000
    values = np.repeat(np.arange(256, dtype=np.uint8), n)
    k = poisson_counts(values, c, np.random.default_rng(c)).reshape(256, n)
    lam = np.arange(256) / 255.0 * c
    mean, var = k.mean(1), k.var(1, ddof=1)
    se_mean = np.sqrt(np.maximum(lam, 1e-12) / n)
    assert np.all(np.abs(mean - lam) <= 5 * se_mean + 1e-12)
    # variance of the sample variance for Poisson: (lam + 2 lam^2 (n/(n-1))) / n
    se_var = np.sqrt((lam + 2 * lam ** 2) / n)
    assert np.all(np.abs(var - lam) <= 5 * se_var + 1e-12)
    assert np.all(k[0] == 0)  # black stays black (lambda = 0)


def test_poisson_sampler_distribution_chi_square():
    """The full distribution, not just two moments: chi-square against SciPy's pmf."""
    rng = np.random.default_rng(7)
    for c, v in [(60, 200), (12, 37), (3, 255)]:
        k = poisson_counts(np.full(200_000, v, np.uint8), c, rng)
        lam = v / 255 * c
        kmax = int(stats.poisson.ppf(0.9999, lam))
        observed = np.bincount(np.minimum(k, kmax), minlength=kmax + 1)
        expected = stats.poisson.pmf(np.arange(kmax + 1), lam) * k.size
        expected[-1] += stats.poisson.sf(kmax, lam) * k.size
        assert stats.chisquare(observed, expected).pvalue > 1e-4


@pytest.mark.parametrize("severity", [1, 3, 5])
def test_shot_noise_output_matches_the_reference_statistics(severity):
    """Mean and std of our uint8 output equal those of imagecorruptions' float output
    (same formula, different random stream) within sampling error."""
    from imagecorruptions.corruptions import shot_noise as ref_shot_noise
    from PIL import Image

    img = np.full((256, 256, 3), 100, np.uint8)
    ours = np.stack([shot_noise(img, severity, np.random.default_rng(s))[0] for s in range(4)]).astype(float)
    np.random.seed(0)  # the reference uses NumPy's global generator
    ref = np.stack([ref_shot_noise(Image.fromarray(img), severity) for _ in range(4)])
    assert abs(ours.mean() - ref.mean()) < 0.01 * ref.mean() + 0.6
    assert abs(ours.std() - ref.std()) < 0.02 * ref.std() + 0.3


def test_mb_sn_is_blur_then_noise_with_one_generator():
    img = card()
    out, params = apply("mb+sn", img, 3, view_rng(1, 2, 3, "mb+sn", 3))
    rng = view_rng(1, 2, 3, "mb+sn", 3)
    blurred, p = apply("mb", img, 3, rng)
    noisy, _ = shot_noise(blurred, 3, rng)
    np.testing.assert_array_equal(out, noisy)
    assert params == p


def test_every_view_is_a_pure_function_of_its_key():
    img = card()
    a, pa = corrupt_view(img, "mb", 4, seed=5, frame=10, drone=2)
    b, pb = corrupt_view(img, "mb", 4, seed=5, frame=10, drone=2)
    np.testing.assert_array_equal(a, b)
    assert pa == pb
    others = [corrupt_view(img, "mb", 4, seed=6, frame=10, drone=2)[1],
              corrupt_view(img, "mb", 4, seed=5, frame=11, drone=2)[1],
              corrupt_view(img, "mb", 4, seed=5, frame=10, drone=3)[1],
              corrupt_view(img, "mb", 3, seed=5, frame=10, drone=2)[1]]
    assert all(o["angle"] != pa["angle"] for o in others)


def test_bad_names_and_levels_are_one_line_errors():
    from swarmgen.config import ConfigError

    with pytest.raises(ConfigError, match="unknown corruption 'blurr'; valid: mb, sn, mb\\+sn"):
        get("blurr")
    for bad in (0, 6, 2.5, True):
        with pytest.raises(ConfigError, match="out of range; use 1..5"):
            apply("mb", card(), bad, np.random.default_rng(0))
