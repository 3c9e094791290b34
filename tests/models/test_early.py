"""``early_oracle``: labelled an oracle, its 8-channel input over a ground plane (analytic depth and
world-coordinate colours), message bytes, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swarmgen.models.context import SwarmContext
from swarmgen.models.early import DEPTH_REF, EarlyOracleFusion
from swarmgen.models.messages import POSE_BYTES
from swarmgen.models.registry import fusion_class
from tests.models._plane import (
    NEIGHBOUR,
    RECEIVER,
    K_of,
    camera,
    context,
    ground_point,
    plane_depth,
    render_tiny,
    rendered_pairs,
    window_range,
)

H = W = 32


def _fusion():
    return EarlyOracleFusion(16, 16, 8, heads=2, dropout=0.0, edge_dim=10)


def _world_xy_image(K, T, pad=0):
    """(3, H + 2 pad, W + 2 pad): channels x / 10, y / 10 of the ground point each pixel sees, and 0.5
    (``pad`` rows and columns beyond each border too)."""
    img = np.zeros((3, H + 2 * pad, W + 2 * pad))
    for r in range(-pad, H + pad):
        for c in range(-pad, W + pad):
            p = ground_point(K, T, r, c)
            img[:, r + pad, c + pad] = (p[0] / 10.0, p[1] / 10.0, 0.5)
    return img


def _scene():
    K = K_of(W, H, 90.0)
    Ti, Tj = camera(**RECEIVER), camera(**NEIGHBOUR)
    di, dj = plane_depth(K, Ti, H, W), plane_depth(K, Tj, H, W)
    images = torch.as_tensor(np.stack([_world_xy_image(K, Ti) * 0 - 1.0, _world_xy_image(K, Tj)]),
                             dtype=torch.float32)
    return K, Ti, Tj, di, dj, images


def test_labelled_an_oracle_everywhere():
    f = _fusion()
    assert fusion_class("early_oracle") is EarlyOracleFusion
    assert f.fusion_name == "early_oracle" and "Oracle" in type(f).__name__
    assert f.oracle is True and f.kind == "early" and f.in_channels == 8
    assert "ORACLE" in repr(f) and "TRUE depth" in repr(f)
    assert "ORACLE" in EarlyOracleFusion.__doc__
    import swarmgen.models.early as early
    assert "ORACLE" in early.__doc__


def test_neighbour_pixels_land_where_the_receiver_sees_the_same_ground_point():
    K, Ti, Tj, di, dj, images = _scene()
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W), depth=np.stack([di, dj]), depth_valid=np.ones((2, H, W)))
    f = _fusion()
    out = f.prepare(images, ctx)
    assert out.shape == (2, 8, H, W) and torch.isfinite(out).all()
    assert torch.equal(out[:, :3], images)
    hit = out[0, 7].numpy() == 1
    assert set(np.unique(out[0, 7].numpy())) <= {0.0, 1.0}
    assert hit.mean() > 0.3
    truth = _world_xy_image(K, Ti, pad=1)                        # a border pixel takes points from up to
    for ch in (0, 1):                                            # half a pixel outside; colour = world point
        lo, hi = window_range(truth[ch], 1, pad=1)
        got = out[0, 3 + ch].numpy()[hit]
        assert ((got >= lo[hit] - 1e-3) & (got <= hi[hit] + 1e-3)).all()
    lo, hi = window_range(DEPTH_REF / plane_depth(K, Ti, H, W, pad=1), 1, pad=1)
    got = out[0, 6].numpy()[hit]
    assert ((got >= lo[hit] * (1 - 2e-3)) & (got <= hi[hit] * (1 + 2e-3))).all()
    assert (out[0, 3:7].numpy()[:, ~hit] == 0).all()
    assert (out[1, 3:] == 0).all()                               # nobody sends to drone 1
    assert f.message_bytes() == H * W * (3 + 2) + POSE_BYTES
    f(torch.zeros(2, 16))                                        # encoding after prepare keeps the log
    assert f.message_bytes() == H * W * 5 + POSE_BYTES


def test_pixels_without_a_surface_are_not_sent():
    K, Ti, Tj, di, dj, images = _scene()
    valid = np.ones((2, H, W), bool)
    valid[1, : H // 2] = False                                   # the sender's upper half is sky
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W), depth=np.stack([di, dj]), depth_valid=valid)
    half = _fusion().prepare(images, ctx)[0, 7].sum()
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W), depth=np.stack([di, dj]), depth_valid=np.ones((2, H, W)))
    full = _fusion().prepare(images, ctx)[0, 7].sum()
    assert 0 < half < full
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W), depth=np.stack([di, dj]), depth_valid=np.zeros((2, H, W)))
    assert (_fusion().prepare(images, ctx)[:, 3:] == 0).all()


def test_needs_the_true_depth():
    K, Ti, Tj, di, dj, images = _scene()
    with pytest.raises(ValueError, match="oracle=True"):
        _fusion().prepare(images, context([[1], [0]], [Ti, Tj], K, (H, W)))
    ctx = context([[1], [0]], [Ti, Tj], K, (2 * H, 2 * W), depth=np.zeros((2, 2 * H, 2 * W)))
    with pytest.raises(ValueError, match="context's K"):
        _fusion().prepare(images, ctx)


@pytest.mark.parametrize("case", ["nan_sender", "non_rigid_sender", "nan_receiver", "k_mismatch", "empty",
                                  "outside"])
def test_bad_input_leaves_the_receiver_its_own_image(case):
    K, Ti, Tj, di, dj, images = _scene()
    poses = np.stack([Ti, Tj])
    Ks = np.stack([K, K])
    ei = [[1], [0]]
    if case == "nan_sender":
        poses[1, 0, 1] = np.nan
    elif case == "non_rigid_sender":
        poses[1, :3, :3] *= 2.0
    elif case == "nan_receiver":
        poses[0, 1, 3] = np.inf
    elif case == "k_mismatch":
        Ks[1] = K_of(2 * W, 2 * H)
    elif case == "empty":
        ei = np.zeros((2, 0), np.int64)
    elif case == "outside":
        poses[1] = camera((0.0, 0.0, 40.0), 180.0, 30.0)
    ctx = context(ei, poses, Ks, (H, W), depth=np.stack([di, dj]), depth_valid=np.ones((2, H, W)))
    out = _fusion().prepare(images, ctx)
    assert torch.isfinite(out).all()
    assert torch.equal(out[:, :3], images) and (out[:, 3:] == 0).all()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return render_tiny(tmp_path_factory.mktemp("early") / "tiny")


def test_on_rendered_frames_the_splat_agrees_with_the_renderers_depth_and_co_visibility(tiny):
    """Each ordered pair alone: the neighbour's pixels land on receiver pixels whose surface it sees
    (stored co-visibility), at the receiver's rendered depth and colour."""
    recalls = []
    for s, j, i, cov in rendered_pairs(tiny):
        n, (h, w) = s.pose.shape[0], s.depth.shape[-2:]
        ctx = SwarmContext(torch.tensor([[j], [i]]), torch.zeros(n, dtype=torch.long), s.pose, s.pose,
                           s.intrinsics, (h, w), s.depth, s.depth_valid)
        img = s.rgb.float() / 255.0
        out = _fusion().prepare(img, ctx)
        hit = out[i, 7].bool().numpy()
        both = hit & cov
        assert hit.sum() > 500 and both.sum() / hit.sum() > 0.95, (j, i)
        recalls.append(both.sum() / cov.sum())
        z = DEPTH_REF / out[i, 6].numpy()[both]
        d = s.depth[i, 0].numpy()[both]
        rel = np.abs(z - d) / d
        assert np.median(rel) < 0.015 and np.quantile(rel, 0.9) < 0.04, (j, i)
        colour = np.abs(out[i, 3:6].numpy() - img[i].numpy()).max(0)[both]
        assert np.median(colour) < 0.03, (j, i)
    assert len(recalls) == 24 and min(recalls) > 0.5 and np.mean(recalls) > 0.7   # forward splats leave holes
