"""The failed-camera corruption ``blackout``: intensity 5 is exactly zeros; 1..4 a dark
soft-edged cover from one side whose covered fraction, measured on the output pixels
of flat images, is 20 / 40 / 60 / 80 %; seeded, registered, usable by the loader."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.corrupt import apply, corrupt_view, get, names
from swarmgen.corrupt.blackout import COVER

SHAPES = [(224, 224), (40, 48), (96, 128)]


def flat(h, w, value=255):
    return np.full((h, w, 3), value, np.uint8)


def covered(out: np.ndarray, value=255) -> np.ndarray:
    """(H, W) darkening of a flat ``value`` image: 0 untouched .. ~1 fully covered
    (the cover's grey is 0..10, so full cover reads >= 1 - 10/255)."""
    return (value - out.astype(np.float64).mean(-1)) / value


def test_registered_with_its_parameters():
    assert "blackout" in names()
    c = get("blackout")
    assert c.params == ("side", "coverage") and not c.needs_context and "\n" not in c.help


@pytest.mark.parametrize("shape", SHAPES)
def test_intensity_5_is_exactly_zeros(shape):
    img = np.random.default_rng(1).integers(0, 256, shape + (3,), dtype=np.uint8)
    out, params = apply("blackout", img, 5, np.random.default_rng(0))
    assert out.dtype == np.uint8 and out.shape == img.shape and not out.any()
    assert params["coverage"] == 1.0


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("level", [1, 2, 3, 4])
def test_cover_fractions_measured_on_the_pixels(shape, level):
    h, w = shape
    for seed in range(6):
        out, params = apply("blackout", flat(h, w), level, np.random.default_rng(seed))
        dark = covered(out)
        # the mean darkening is the covered fraction times (1 - grey/255), grey in 0..10
        assert COVER[level - 1] * (1 - 10 / 255) - 0.01 <= dark.mean() <= COVER[level - 1] + 0.01, (seed, dark.mean())
        assert params["coverage"] == pytest.approx(COVER[level - 1], abs=2e-4)
        assert 0 <= dark.min() and dark.max() <= 1.0 + 1e-9
        # soft edge: pixels between untouched and covered exist, and few of them (a rim)
        mid = (dark > 0.1) & (dark < 0.85)
        assert 0 < mid.mean() < 0.25


def side_of(dark: np.ndarray) -> int:
    """The image side the cover sits on, judged from the pixels: the border with the
    most darkening (0 top, 1 right, 2 bottom, 3 left)."""
    return int(np.argmax([dark[0].mean(), dark[:, -1].mean(), dark[-1].mean(), dark[:, 0].mean()]))


def test_cover_enters_from_the_drawn_side_and_sides_vary():
    sides = set()
    for seed in range(24):
        out, params = apply("blackout", flat(64, 80), 2, np.random.default_rng(seed))
        dark = covered(out)
        s = int(params["side"])
        assert side_of(dark) == s
        opposite = {0: dark[-1], 1: dark[:, 0], 2: dark[0], 3: dark[:, -1]}[s]
        assert opposite.max() < 0.05                  # 40 % from one side leaves the far border clear
        sides.add(s)
    assert sides == {0, 1, 2, 3}


def test_cover_keeps_the_uncovered_image_and_darkens_under_it():
    img = np.random.default_rng(3).integers(30, 256, (60, 70, 3), dtype=np.uint8)
    out, _ = apply("blackout", img, 3, np.random.default_rng(5))
    dark = covered(apply("blackout", flat(60, 70), 3, np.random.default_rng(5))[0])
    clear, under = dark < 1e-9, dark > 0.999 - 10 / 255
    np.testing.assert_array_equal(out[clear], img[clear])            # untouched outside the blob
    assert out[under].max() <= 10                                   # the cover's grey inside it


def test_seeded_like_every_corruption():
    img = flat(48, 64, 200)
    a, pa = corrupt_view(img, "blackout", 2, 7, 3, 1)
    b, pb = corrupt_view(img, "blackout", 2, 7, 3, 1)
    np.testing.assert_array_equal(a, b)
    assert pa == pb
    others = [corrupt_view(img, "blackout", 2, 7, 3, d)[0] for d in range(2, 8)]
    assert any(not np.array_equal(a, o) for o in others)


def test_levels_cover_more_and_more():
    img = flat(50, 50)
    means = [covered(apply("blackout", img, lv, np.random.default_rng(0))[0]).mean() for lv in (1, 2, 3, 4, 5)]
    assert np.all(np.diff(means) > 0.1), means
