"""Physically grounded motion blur: flow from depth and the real camera motion."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import ConfigError
from swarmgen.corrupt import apply, corrupt_view
from swarmgen.corrupt.ego_motion import ego_motion_blur
from swarmgen.flight.camera import intrinsics

K = intrinsics(96, 64, 90.0)


def moving(velocity):
    """Poses of a camera looking straight down (+z world down the optical axis)
    moving at ``velocity`` m/s in its own x (image right) direction."""
    base = np.eye(4)
    base[:3, :3] = np.diag([1.0, -1.0, -1.0])  # x right, looking down
    base[:3, 3] = (0, 0, 50)

    def poses_at(offsets):
        T = np.repeat(base[None], len(offsets), 0)
        T[:, 0, 3] += velocity * np.asarray(offsets)
        return T
    return poses_at


def stripes():
    img = np.zeros((64, 96, 3), np.uint8)
    img[:, 40:44] = 255
    return img


def test_no_motion_no_blur():
    img = np.random.default_rng(0).integers(0, 256, (64, 96, 3), dtype=np.uint8)
    out, p = ego_motion_blur(img, np.full((64, 96), 30.0, np.float32), K, moving(0.0), 1 / 15)
    np.testing.assert_array_equal(out, img)
    assert p["max_flow"] == 0


def test_sideways_motion_smears_by_the_projected_distance():
    """Moving 30 m/s for 1/15 s at 50 m: flow = f * 2 m / 50 m pixels, uniform; a 4-px
    bright bar spreads over bar + flow pixels and keeps its total energy."""
    depth = np.full((64, 96), 50.0, np.float32)
    img = stripes()
    out, p = ego_motion_blur(img, depth, K, moving(30.0), 1 / 15)
    f = K[0, 0]
    flow = f * 30.0 / 15 / 50.0
    assert p["max_flow"] == pytest.approx(flow / 2, rel=1e-6)  # half the exposure each side
    row = out[32, :, 0].astype(float)
    width = (row > 8).sum()
    assert abs(width - (4 + flow)) <= 2
    assert abs(row.sum() - 4 * 255) < 0.03 * 4 * 255
    assert (out[:, :, 0] == out[32:33, :, 0]).all()  # same blur on every row


def test_near_surfaces_blur_more_than_far_ones():
    img = np.zeros((64, 96, 3), np.uint8)
    img[:, 20:22] = 255
    img[:, 70:72] = 255
    depth = np.full((64, 96), 80.0, np.float32)
    depth[:, :48] = 20.0  # the left bar is 4x nearer
    out, _ = ego_motion_blur(img, depth, K, moving(60.0), 1 / 15)  # flows 9.6 px vs 2.4 px
    left = (out[32, :48, 0] > 8).sum()
    right = (out[32, 48:, 0] > 8).sum()
    assert left > right + 2


def test_needs_context_and_is_deterministic():
    img = stripes()
    with pytest.raises(ConfigError, match="mb_ego needs the view's depth"):
        apply("mb_ego", img, 3, np.random.default_rng(0))
    ctx = {"depth": np.full((64, 96), 40.0, np.float32), "K": K, "poses_at": moving(20.0)}
    a, pa = corrupt_view(img, "mb_ego", 5, 0, 1, 2, ctx)
    b, pb = corrupt_view(img, "mb_ego", 5, 0, 1, 2, ctx)
    np.testing.assert_array_equal(a, b)
    weak, pw = corrupt_view(img, "mb_ego", 1, 0, 1, 2, ctx)
    assert pw["max_flow"] < pa["max_flow"]
