"""ImageNet-C corruptions of photometric / weather / compression / blur_defocus.

Checked for every severity on two image sizes (shape, dtype, determinism, seed
dependence, monotone severity) and against the reference package
``imagecorruptions`` 1.1.2 (test-only; those tests skip without it):

- deterministic ones (brightness, contrast, defocus_blur, jpeg) pixel by pixel;
- random ones (fog, snow) pixel by pixel *at equal random draws* -- their draws are
  made in the reference's order through the ``uniform``/``normal`` methods that
  ``numpy.random.RandomState`` shares with ``Generator``, so a RandomState seeded like
  the reference's global one replays its numbers -- and statistically over seeds
  with real ``Generator`` draws; gaussian_noise statistically only (it draws float32
  standard normals, not the reference's float64 stream).
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from swarmgen.corrupt.registry import REGISTRY, names

names()  # register everything in the registry's own order before importing modules below
from swarmgen.corrupt import blur_defocus, compression, photometric, weather  # noqa: E402

MODULES = {"brightness": photometric, "contrast": photometric, "gaussian_noise": photometric,
           "fog": weather, "snow": weather, "defocus_blur": blur_defocus, "jpeg": compression}
NAMES = list(MODULES)
RANDOM = {"gaussian_noise", "fog", "snow"}
SHAPES = [(224, 224), (96, 128)]
SEVERITIES = (1, 2, 3, 4, 5)
REF_NAME = {"jpeg": "jpeg_compression"}


def scene_image(h: int, w: int) -> np.ndarray:
    """A real-looking RGB test card: smooth gradients, a cosine ring pattern, a
    saturated rectangle, a disk, a shadow band, black / white / grey patches."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    img = np.stack([40 + 170 * x / (w - 1),
                    40 + 170 * y / (h - 1),
                    120 + 80 * np.cos(np.hypot(x - w / 2, y - h / 2) / (0.15 * min(h, w)))], axis=-1)
    img[h // 5:h // 2, w // 6:w // 2] = (230, 60, 40)
    img[np.hypot(y - 0.65 * h, x - 0.7 * w) < 0.18 * min(h, w)] = (30, 40, 160)
    img[int(0.75 * h):int(0.85 * h), :] *= 0.4
    s = max(4, min(h, w) // 12)
    img[2:2 + s, 2:2 + s] = 0
    img[2:2 + s, 2 + s:2 + 2 * s] = 255
    img[2:2 + s, 2 + 2 * s:2 + 3 * s] = 128
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def run(name: str, image: np.ndarray, severity: int, seed) -> tuple[np.ndarray, dict]:
    rng = seed if isinstance(seed, np.random.RandomState) else np.random.default_rng(seed)
    return REGISTRY[name].fn(image, severity, rng)


def mad(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(np.float64) - b).mean())


# ---------------------------------------------------------------- contract

@pytest.mark.parametrize("name", NAMES)
def test_registered(name):
    c = REGISTRY[name]
    assert "ImageNet-C" in c.help and "\n" not in c.help
    out, params = run(name, scene_image(96, 128), 3, 0)
    assert set(params) == set(c.params)
    assert all(isinstance(v, float) for v in params.values())


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("name", NAMES)
def test_shape_dtype_determinism(name, shape):
    img = scene_image(*shape)
    before = img.copy()
    for s in SEVERITIES:
        out, params = run(name, img, s, 7)
        assert out.dtype == np.uint8 and out.shape == img.shape
        again, params2 = run(name, img, s, 7)
        np.testing.assert_array_equal(out, again)
        assert params == params2
        other, _ = run(name, img, s, 8)
        if name in RANDOM:
            assert not np.array_equal(out, other)
        else:  # deterministic: the generator is not consulted
            np.testing.assert_array_equal(out, other)
    np.testing.assert_array_equal(img, before)  # input untouched


def test_global_numpy_rng_untouched():
    img = scene_image(96, 128)
    np.random.seed(123)
    state = np.random.get_state()[1].copy()
    for name in NAMES:
        run(name, img, 5, 1)
    np.testing.assert_array_equal(np.random.get_state()[1], state)


def test_fog_any_size_uses_larger_map():
    img = scene_image(300, 520)
    out, params = run("fog", img, 2, 0)
    assert out.shape == img.shape and params == {"mapsize": 1024.0}
    assert run("fog", scene_image(224, 224), 2, 0)[1] == {"mapsize": 256.0}
    assert run("fog", scene_image(96, 128), 2, 0)[1] == {"mapsize": 128.0}


def test_snow_angle_range():
    angles = [run("snow", scene_image(96, 128), 1, k)[1]["angle"] for k in range(20)]
    assert all(-135 <= a <= -45 for a in angles) and len(set(angles)) == 20


# ---------------------------------------------------------------- severity
# Measure: mean absolute difference to the clean image (0..255 scale), per seed
# with the same seed at every level; fog and snow see notes below.

@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("name", ["brightness", "contrast", "gaussian_noise", "defocus_blur", "jpeg"])
def test_severity_monotone_mad(name, shape):
    img = scene_image(*shape)
    for seed in range(3):
        d = [mad(run(name, img, s, seed)[0], img) for s in SEVERITIES]
        assert np.all(np.diff(d) > 0), (name, d)


@pytest.mark.parametrize("shape", SHAPES)
def test_severity_monotone_fog(shape):
    # Fog levels 3 and 4 share the strength 2.5 (only the fractal's roughness
    # changes), so the mean abs difference may tie or invert for a given seed;
    # the structural loss 1 - SSIM grows strictly for every seed.
    from skimage.metrics import structural_similarity
    img = scene_image(*shape)
    for seed in range(4):
        loss = [1 - structural_similarity(img, run("fog", img, s, seed)[0], channel_axis=2)
                for s in SEVERITIES]
        assert np.all(np.diff(loss) > 0), loss


@pytest.mark.parametrize("shape", SHAPES)
def test_severity_monotone_snow(shape):
    # Measure: mean brightening (= mean abs difference, snow only brightens), mean
    # over 8 seeds.  ImageNet-C's snow levels 2 and 3 give the same brightening
    # (fewer but larger flakes; the reference plateaus too: 72.9 -> 72.5 on 224x224),
    # so 2 -> 3 may only stay within 2 grey levels; every other step grows by > 5.
    img = scene_image(*shape)
    d = np.mean([[run("snow", img, s, k)[0].mean() - img.mean() for s in SEVERITIES]
                 for k in range(8)], axis=0)
    steps = np.diff(d)
    assert steps[0] > 5 and steps[2] > 5 and steps[3] > 5, d
    assert abs(steps[1]) < 2, d


# ---------------------------------------------------------------- gaussian noise

@pytest.mark.parametrize("severity", SEVERITIES)
def test_gaussian_noise_std(severity):
    """Residual on a mid-grey image: sigma = c * 255 within 3 %.  The robust
    estimate IQR / 1.349 ignores the clipped tails (level 5: sigma = 97 > 128 / 1.35);
    the plain std is checked where clipping is under 1 % (levels 1..3)."""
    c = photometric.GAUSSIAN_NOISE[severity - 1]
    grey = np.full((96, 128, 3), 128, np.uint8)
    res = run("gaussian_noise", grey, severity, 11)[0].astype(np.float64) - 128
    q1, q3 = np.percentile(res, [25, 75])
    assert (q3 - q1) / 1.349 == pytest.approx(c * 255, rel=0.03)
    assert abs(np.median(res)) <= 1.0
    if severity <= 3:
        assert res.std() == pytest.approx(c * 255, rel=0.03)


# ---------------------------------------------------------------- reference

@pytest.fixture(scope="module")
def ref():
    import imagecorruptions as ic  # a required test dependency (Makefile): fail, never skip

    return ic


@contextlib.contextmanager
def global_seed(seed: int):
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


def reference(ic, name: str, img: np.ndarray, severity: int, seed: int = 0) -> np.ndarray:
    """The reference's float output (before its ``np.uint8`` truncation)."""
    from PIL import Image
    fn = getattr(ic.corruptions, REF_NAME.get(name, name))
    with global_seed(seed):
        return np.asarray(fn(Image.fromarray(img), severity), dtype=np.float64)


@pytest.fixture
def float_alias(monkeypatch):
    # imagecorruptions' plasma_fractal uses np.float_, removed in NumPy 2.
    monkeypatch.setattr(np, "float_", np.float64, raising=False)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("name", ["brightness", "contrast", "defocus_blur"])
def test_deterministic_match_reference(ref, name, shape):
    """|ours - reference float| <= 0.5 (+1e-3): ours is the rounded value of the
    same operation, computed in float32 (OpenCV float HSV for brightness instead of
    skimage's float64 rgb2hsv/hsv2rgb; cv2.filter2D on uint8 -> float32 instead of
    float64 per channel), so only float32 ulps decide rounding ties.  Against
    ``imagecorruptions.corrupt`` (which truncates with np.uint8) ours is 0 or 1 higher."""
    img = scene_image(*shape)
    for s in SEVERITIES:
        ours = run(name, img, s, 0)[0].astype(np.float64)
        theirs = reference(ref, name, img, s)
        assert np.abs(ours - theirs).max() <= 0.5 + 1e-3, (name, s)
        # every pixel off np.rint(reference) is a rounding tie: brightness adds
        # c * 255 = 25.5, 76.5, 127.5 to V at levels 1, 3, 5, so ties are common
        off = ours != np.rint(theirs)
        assert np.all(np.abs(theirs[off] % 1 - 0.5) < 1e-3), (name, s)
        assert set(np.unique(ours - ref.corrupt(img, s, REF_NAME.get(name, name)))) <= {0.0, 1.0}


@pytest.mark.parametrize("shape", SHAPES)
def test_jpeg_matches_reference(ref, shape):
    """PIL (reference) and OpenCV both wrap libjpeg-turbo with the IJG quality
    scaling, 4:2:0 subsampling and the islow DCT: identical bytes with the wheels in
    use here.  The tolerance (mean 0.5, max 8 grey levels) leaves room for other
    libjpeg builds (IDCT / fancy-upsampling variants) but not for other qualities:
    neighbouring qualities differ by > 4 grey levels on average at 224x224."""
    img = scene_image(*shape)
    for s in SEVERITIES:
        ours = run("jpeg", img, s, 0)[0].astype(np.float64)
        theirs = reference(ref, "jpeg", img, s)
        d = np.abs(ours - theirs)
        assert d.mean() <= 0.5 and d.max() <= 8, (s, d.mean(), d.max())


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("name", ["fog", "snow"])
def test_random_match_reference_at_equal_draws(ref, float_alias, name, shape):
    """With the reference's random numbers (RandomState replaying its global
    stream) the pipeline is the same: |ours - reference float| <= 0.5 (+1e-3), i.e.
    rounding only (float32 vs float64, filter2D line kernel vs shift-and-add)."""
    img = scene_image(*shape)
    for s in SEVERITIES:
        ours = run(name, img, s, np.random.RandomState(5))[0].astype(np.float64)
        theirs = reference(ref, name, img, s, seed=5)
        assert np.abs(ours - theirs).max() <= 0.5 + 1e-3, (name, s)


# Tolerances (0..255 scale) on the mean over seeds of each statistic; about four
# standard errors of the difference of the two means at these seed counts (fog's
# mean brightening varies by ~10 grey levels from seed to seed, snow's by ~1).
STATS_TOL = {"fog": dict(seeds=32, shift=8.0, std=3.0, mad=3.0),
             "snow": dict(seeds=16, shift=1.5, std=1.0, mad=1.5)}


@pytest.mark.parametrize("name", ["fog", "snow"])
def test_random_statistics_match_reference(ref, float_alias, name):
    """Over seeds (Generator draws for ours, the global stream for the reference):
    mean brightening, output std and mean abs difference to the clean image agree."""
    tol = STATS_TOL[name]
    img = scene_image(224, 224)

    def stats(out):
        out = np.asarray(out, np.float64)
        return out.mean() - img.mean(), out.std(), mad(out, img)

    for s in SEVERITIES:
        ours = np.mean([stats(run(name, img, s, 1000 + k)[0]) for k in range(tol["seeds"])], axis=0)
        theirs = np.mean([stats(reference(ref, name, img, s, seed=k)) for k in range(tol["seeds"])], axis=0)
        diff = np.abs(ours - theirs)
        assert diff[0] <= tol["shift"] and diff[1] <= tol["std"] and diff[2] <= tol["mad"], (s, ours, theirs)


@pytest.mark.parametrize("severity", SEVERITIES)
def test_gaussian_noise_matches_reference_std(ref, severity):
    """Both clip at 0 and 1; on mid-grey the residual std (clipped tails included)
    agrees within 2 %."""
    grey = np.full((96, 128, 3), 128, np.uint8)
    ours = run("gaussian_noise", grey, severity, 3)[0].astype(np.float64) - 128
    theirs = reference(ref, "gaussian_noise", grey, severity, seed=3) - 128
    assert ours.std() == pytest.approx(theirs.std(), rel=0.02)
