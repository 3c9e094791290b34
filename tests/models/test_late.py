"""``late`` fusion: message bytes, placement over a ground plane (analytic depth), merge by confidence,
gradients, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swarmgen.models.context import SwarmContext
from swarmgen.models.late import LateFusion
from swarmgen.models.messages import POSE_BYTES
from swarmgen.models.registry import fusion_class
from tests.models._plane import (
    NEIGHBOUR,
    RECEIVER,
    K_of,
    camera,
    context,
    plane_depth,
    render_tiny,
    rendered_pairs,
    window_range,
)

H = W = 32
N_CLASSES = 5


def _fusion(**kw):
    return LateFusion(16, 16, 8, heads=2, dropout=0.0, edge_dim=10, **kw)


def _scene(size=(H, W)):
    h, w = size
    K = K_of(w, h, 90.0)
    Ti, Tj = camera(**RECEIVER), camera(**NEIGHBOUR)
    return K, Ti, Tj, plane_depth(K, Ti, h, w), plane_depth(K, Tj, h, w)


def _predictions(di, dj, *, own_logit=0.0, nb_logit=6.0, nb_class=2):
    """Drone 0 (receiver) unsure (all logits ``own_logit`` on class 0, else 0), drone 1 sure of ``nb_class``."""
    depth = torch.as_tensor(np.stack([di, dj]), dtype=torch.float32)[:, None]
    logits = torch.zeros(2, N_CLASSES, H, W)
    logits[0, 0] = own_logit
    logits[1, nb_class] = nb_logit
    return depth, logits


def test_registered_kind_and_bytes():
    assert fusion_class("late") is LateFusion
    f = _fusion()
    assert f.kind == "late" and not f.oracle and f.communicates
    K, Ti, Tj, di, dj = _scene()
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W))
    depth, logits = _predictions(di, dj)
    f.merge(depth, logits, ctx)
    assert f.message_bytes() == (H // 2) * (W // 2) * (2 + 1 + 1) + POSE_BYTES
    full = _fusion(stride=1)
    full.merge(depth, logits, ctx)
    assert full.message_bytes() == H * W * 4 + POSE_BYTES
    f(torch.zeros(2, 16))                                        # the vector path (``none``'s) sends nothing itself
    assert f.message_bytes() == 0
    with pytest.raises(ValueError, match="stride"):
        _fusion(stride=0)


@pytest.mark.parametrize("stride", [1, 2])
def test_confident_neighbour_replaces_depth_with_the_receivers_analytic_depth(stride):
    K, Ti, Tj, di, dj = _scene()
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W))
    depth, logits = _predictions(np.full_like(di, 77.0), dj)    # the receiver's own depth guess is wrong
    f = _fusion(stride=stride)
    d, lg = f.merge(depth, logits, ctx)
    changed = (d[0, 0] != 77.0).numpy()
    assert changed.mean() > 0.3
    r = stride + 1                                               # nearest placement on the sent grid
    lo, hi = window_range(plane_depth(K, Ti, H, W, pad=r), r, pad=r)
    got = d[0, 0].numpy()[changed]
    assert ((got >= lo[changed] * (1 - 2e-3)) & (got <= hi[changed] * (1 + 2e-3))).all()
    assert (lg[0].argmax(0).numpy()[changed] == 2).all()         # the neighbour's class now wins
    assert (lg[0].argmax(0).numpy()[~changed] == 0).all()
    assert torch.equal(lg[0][:, torch.as_tensor(~changed)], logits[0][:, torch.as_tensor(~changed)])
    # the neighbour itself hears nobody
    assert torch.equal(d[1], depth[1]) and torch.equal(lg[1], logits[1])
    assert f.last_replaced[0] == pytest.approx(changed.mean()) and f.last_replaced[1] == 0


def test_boost_is_the_neighbours_log_odds():
    K, Ti, Tj, di, dj = _scene()
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W))
    depth, logits = _predictions(di, dj, nb_logit=2.0)
    _, lg = _fusion(stride=1).merge(depth, logits, ctx)
    p = np.exp(2.0) / (np.exp(2.0) + N_CLASSES - 1)              # the neighbour's softmax max
    c = np.round(p * 255) / 255                                  # as sent: uint8
    boost = np.log(c * (N_CLASSES - 1) / (1 - c))
    took = (lg[0, 2] != 0).numpy()
    assert took.mean() > 0.3
    np.testing.assert_allclose(lg[0, 2].numpy()[took], boost, rtol=1e-5)
    assert (lg[0, [0, 1, 3, 4]] == 0).all()


def test_less_confident_neighbour_changes_nothing():
    K, Ti, Tj, di, dj = _scene()
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W))
    depth, logits = _predictions(di * 1.1, dj, own_logit=8.0, nb_logit=1.0)
    d, lg = _fusion().merge(depth, logits, ctx)
    assert torch.equal(d, depth) and torch.equal(lg, logits)


def test_merge_is_differentiable_in_both_drones_predictions():
    K, Ti, Tj, di, dj = _scene()
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W))
    depth, logits = _predictions(np.full_like(di, 77.0), dj, nb_logit=2.0)
    depth.requires_grad_(True)
    logits.requires_grad_(True)
    d, lg = _fusion().merge(depth, logits, ctx)
    (d[0].sum() + lg[0, 2].sum() + lg[0, 0].sum()).backward()
    took = (d[0, 0] != 77.0).detach()
    assert depth.grad[1].abs().sum() > 0                         # the sender's depth is trained through z_j
    assert (depth.grad[0, 0][took] == 0).all() and (depth.grad[0, 0][~took] == 1).all()
    assert logits.grad[1].abs().sum() > 0                        # ... and its confidence through the boost
    assert (logits.grad[0, 0] == 1).all()


def _two_neighbours():
    """Receiver 0, neighbour 1 (good), neighbour 2 (the one made bad), edges 1 -> 0 and 2 -> 0."""
    K, Ti, Tj, di, dj = _scene()
    Tk = camera((-5.0, 4.0, 45.0), -10.0, -65.0)
    dk = plane_depth(K, Tk, H, W)
    depth = torch.as_tensor(np.stack([np.full_like(di, 77.0), dj, dk]), dtype=torch.float32)[:, None]
    logits = torch.zeros(3, N_CLASSES, H, W)
    logits[1, 2] = 6.0
    logits[2, 3] = 7.0
    return K, [Ti, Tj, Tk], depth, logits


@pytest.mark.parametrize("case", ["nan_sender", "non_rigid_sender", "k_mismatch", "outside"])
def test_a_bad_neighbour_contributes_nothing(case):
    K, poses, depth, logits = _two_neighbours()
    Ks = np.stack([K, K, K])
    poses = np.stack(poses)
    good = context([[1], [0]], poses, Ks, (H, W))
    ref_d, ref_lg = _fusion().merge(depth, logits, good)
    if case == "nan_sender":
        poses[2, 1, 3] = np.nan
    elif case == "non_rigid_sender":
        poses[2, :3, :3] *= 0.7
    elif case == "k_mismatch":
        Ks[2] = K_of(2 * W, 2 * H)
    elif case == "outside":
        poses[2] = camera((0.0, 0.0, 40.0), 180.0, 30.0)
    both = context([[1, 2], [0, 0]], poses, Ks, (H, W))
    d, lg = _fusion().merge(depth, logits, both)
    assert torch.isfinite(d).all() and torch.isfinite(lg).all()
    assert torch.equal(d[0], ref_d[0]) and torch.equal(lg[0], ref_lg[0])
    # the same neighbour, left good, does contribute (the case is not vacuous)
    if case != "outside":
        fine = context([[1, 2], [0, 0]], np.stack(_two_neighbours()[1]), np.stack([K, K, K]), (H, W))
        d2, _ = _fusion().merge(depth, logits, fine)
        assert not torch.equal(d2[0], ref_d[0])


@pytest.mark.parametrize("case", ["nan_receiver", "non_rigid_receiver", "receiver_k", "empty", "self_loops"])
def test_receiver_keeps_its_own_prediction(case):
    K, poses, depth, logits = _two_neighbours()
    poses = np.stack(poses)
    Ks = np.stack([K, K, K])
    ei = [[1, 2], [0, 0]]
    if case == "nan_receiver":
        poses[0, 0, 0] = np.nan
    elif case == "non_rigid_receiver":
        poses[0, :3, 1] = 0.0
    elif case == "receiver_k":
        Ks[0] = K_of(W // 2, H // 2)
    elif case == "empty":
        ei = np.zeros((2, 0), np.int64)
    elif case == "self_loops":
        ei = [[0, 1, 2], [0, 1, 2]]
    f = _fusion()
    d, lg = f.merge(depth, logits, context(ei, poses, Ks, (H, W)))
    assert torch.equal(d, depth) and torch.equal(lg, logits)
    assert f.message_bytes() == (H // 2) * (W // 2) * 4 + POSE_BYTES   # still sent; nothing could be used


def test_shape_errors():
    K, Ti, Tj, di, dj = _scene()
    depth, logits = _predictions(di, dj)
    ctx = context([[1], [0]], [Ti, Tj], K, (2 * H, 2 * W))
    with pytest.raises(ValueError, match="context's K is for 64x64"):
        _fusion().merge(depth, logits, ctx)
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W))
    with pytest.raises(ValueError, match="share M, H, W"):
        _fusion().merge(depth[:, :, :-2], logits, ctx)
    with pytest.raises(ValueError, match="at most 256 classes"):
        _fusion().merge(depth, torch.zeros(2, 300, H, W), ctx)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return render_tiny(tmp_path_factory.mktemp("late") / "tiny")


def test_on_rendered_frames_a_perfect_neighbour_gives_the_receiver_its_true_depth_and_classes(tiny):
    """Sender j predicts its rendered depth and classes (sure of them), receiver i knows nothing:
    where j's message replaces i's prediction, it is i's rendered depth and class (stored
    co-visibility says which of i's pixels j sees)."""
    recalls = []
    for s, j, i, cov in rendered_pairs(tiny):
        n, (h, w) = s.pose.shape[0], s.depth.shape[-2:]
        ctx = SwarmContext(torch.tensor([[j], [i]]), torch.zeros(n, dtype=torch.long), s.pose, s.pose,
                           s.intrinsics, (h, w))
        seg = s.segmentation.long()
        depth = torch.where(s.depth_valid, s.depth, torch.zeros_like(s.depth))   # sky: nothing to place
        depth[i] = 1234.0
        logits = torch.zeros(n, N_CLASSES, h, w)
        logits[j] = torch.nn.functional.one_hot(seg[j], N_CLASSES).permute(2, 0, 1).float() * 8.0
        d, lg = _fusion().merge(depth, logits, ctx)
        took = (d[i, 0] != 1234.0).numpy()
        both = took & cov
        assert took.sum() > 500 and both.sum() / took.sum() > 0.93, (j, i)
        recalls.append(both.sum() / cov.sum())
        truth = s.depth[i, 0].numpy()[both]
        rel = np.abs(d[i, 0].numpy()[both] - truth) / truth
        assert np.median(rel) < 0.04 and np.quantile(rel, 0.9) < 0.15, (j, i)      # half-resolution message
        assert (lg[i].argmax(0) == seg[i]).numpy()[both].mean() > 0.8, (j, i)
    assert len(recalls) == 24 and min(recalls) > 0.5 and np.mean(recalls) > 0.7


def test_sent_predictions_are_placed_and_the_own_ones_kept():
    """Under latency the caller passes the predictions of the views the drones sent: those travel,
    each receiver's own part stays its current prediction."""
    K, Ti, Tj, di, dj = _scene()
    ctx = context([[1], [0]], [Ti, Tj], K, (H, W))
    sent_depth, logits = _predictions(np.full_like(di, 77.0), dj)
    current = sent_depth.clone()
    current[1] = 500.0
    current_logits = logits.clone()
    current_logits[1] = 0.0
    ref_d, ref_lg = _fusion().merge(sent_depth, logits, ctx)
    d, lg = _fusion().merge(current, current_logits, ctx, depth_sent=sent_depth, logits_sent=logits)
    assert torch.equal(d[0], ref_d[0]) and torch.equal(lg[0], ref_lg[0])
    assert torch.equal(d[1], current[1]) and torch.equal(lg[1], current_logits[1])
    moved, _ = _fusion().merge(current, current_logits, ctx)
    assert not torch.equal(moved[0], ref_d[0])
