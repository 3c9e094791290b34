"""swarmgen.models.reproject against NumPy per-pixel loops and analytic ground-plane depth."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swarmgen.models.context import scaled_intrinsics
from swarmgen.models.reproject import edge_ok, intrinsics_ok, relative_pose, reproject, rigid_ok, splat, splat_edges
from tests.models._plane import (
    NEIGHBOUR,
    RECEIVER,
    K_of,
    camera,
    ground_point,
    plane_depth,
    reproject_loop,
    splat_loop,
    to_pixel,
    window_range,
)

H = W = 24


def _t(a):
    return torch.as_tensor(np.asarray(a), dtype=torch.float32)


def test_reproject_matches_a_per_pixel_loop():
    rng = np.random.default_rng(3)
    E = 3
    Ks = [K_of(W, H, fov) for fov in (70.0, 90.0, 100.0)]
    Kd = [K_of(W, H, fov) for fov in (90.0, 60.0, 80.0)]
    Ts = [camera(rng.uniform(-50, 50, 3) + [0, 0, 60], *rng.uniform(-180, 180, 1), -rng.uniform(20, 80),
                 rng.uniform(-10, 10)) for _ in range(E)]
    Td = [camera(rng.uniform(-50, 50, 3) + [0, 0, 60], *rng.uniform(-180, 180, 1), -rng.uniform(20, 80),
                 rng.uniform(-10, 10)) for _ in range(E)]
    depth = rng.uniform(5.0, 120.0, (E, H, W))
    uv, z = reproject(_t(depth), _t(Ks), _t(Kd), relative_pose(_t(Td), _t(Ts)))
    for e in range(E):
        uv_ref, z_ref = reproject_loop(depth[e], Ks[e], Ts[e], Kd[e], Td[e])
        np.testing.assert_allclose(z[e].numpy(), z_ref, rtol=1e-4, atol=2e-3)
        front = z_ref > 1.0                                    # far from the singular plane z = 0
        np.testing.assert_allclose(uv[e].numpy()[front], uv_ref[front], rtol=1e-4, atol=5e-3)


def test_splat_matches_a_per_pixel_z_buffer_over_all_incoming_edges():
    rng = np.random.default_rng(5)
    E, C, h, w, n = 5, 2, 10, 9, 3
    values = rng.normal(size=(E, C, h, w))
    uv = rng.uniform(-2, 9, (E, h, w, 2))                     # some outside the 7 x 8 receiver grid
    z = rng.uniform(-5, 50, (E, h, w))                         # some behind the receiver
    valid = rng.random((E, h, w)) > 0.2
    receiver = np.array([0, 0, 1, 0, 2])
    out = splat(_t(values), _t(uv), _t(z), torch.as_tensor(valid), torch.as_tensor(receiver), n, (7, 8))
    # the reference sees the float32 values the torch code sees
    ref_v, ref_z, ref_hit, ref_edge = splat_loop(values.astype(np.float32), uv.astype(np.float32),
                                                 z.astype(np.float32), valid, receiver, n, 7, 8)
    np.testing.assert_array_equal(out.hit[:, 0].numpy(), ref_hit)
    np.testing.assert_array_equal(out.source.numpy(), ref_edge)
    np.testing.assert_allclose(out.z[:, 0].numpy(), ref_z, rtol=1e-6)
    np.testing.assert_allclose(out.values.numpy(), ref_v, rtol=1e-6)
    assert ref_hit.sum() > 30 and (~ref_hit).sum() > 10         # the case is not degenerate


def test_splat_values_keep_their_gradient():
    values = torch.arange(4.0).reshape(1, 1, 2, 2).requires_grad_(True)
    uv = _t([[[[0, 0], [1, 0]], [[0, 1], [0.4, 0.4]]]])       # the last pixel lands on (0, 0) too, nearer
    z = _t([[[5.0, 5.0], [5.0, 2.0]]])
    out = splat(values, uv, z, torch.ones(1, 2, 2, dtype=torch.bool), torch.tensor([0]), 1, (2, 2))
    assert out.values[0, 0].tolist() == [[3.0, 1.0], [2.0, 0.0]]
    out.values.sum().backward()
    assert values.grad[0, 0].tolist() == [[0.0, 1.0], [1.0, 1.0]]   # pixel 0 lost the z-buffer


def _scene(size=(32, 32)):
    h, w = size
    K = K_of(w, h, 90.0)
    Ti, Tj = camera(**RECEIVER), camera(**NEIGHBOUR)
    return K, Ti, Tj, plane_depth(K, Ti, h, w), plane_depth(K, Tj, h, w)


def test_ground_plane_splat_gives_the_receivers_analytic_depth_where_co_visible():
    h = w = 32
    K, Ti, Tj, di, dj = _scene((h, w))
    assert (di > 0).all() and (dj > 0).all()                   # both look at the ground everywhere
    poses = _t(np.stack([Ti, Tj]))
    Ks = _t(np.stack([K, K]))
    ei = torch.tensor([[1], [0]])                              # j = 1 sends to i = 0
    depth = _t(np.stack([di, dj]))
    vals = torch.zeros(2, 1, h, w)
    out = splat_edges(vals, depth, torch.ones(2, h, w, dtype=torch.bool), ei, poses, poses, Ks)
    hit = out.hit[0, 0].numpy()
    lo, hi = window_range(plane_depth(K, Ti, h, w, pad=1), 1, pad=1)   # a border pixel takes points from
    z = out.z[0, 0].numpy()                                           # up to half a pixel outside
    assert ((z[hit] >= lo[hit] * (1 - 1e-4)) & (z[hit] <= hi[hit] * (1 + 1e-4))).all()   # within 1 px
    assert (out.z[1] == 0).all() and not out.hit[1].any()       # nobody sends to drone 1
    # co-visible receiver pixels (their ground point inside j's image, away from the border) are filled
    covis = np.zeros((h, w), bool)
    for r in range(h):
        for c in range(w):
            u, v, zz = to_pixel(K, Tj, ground_point(K, Ti, r, c))
            covis[r, c] = zz > 0 and 1 <= u <= w - 2 and 1 <= v <= h - 2
    assert covis.sum() > 0.3 * h * w
    assert hit[covis].mean() > 0.9
    assert not hit[~covis & ~_dilate(covis, 2)].any()           # nothing lands far outside the overlap


def _dilate(mask, r):
    out = mask.copy()
    for dr in range(-r, r + 1):
        for dc in range(-r, r + 1):
            out |= np.roll(np.roll(mask, dr, 0), dc, 1)
    return out


def test_z_buffer_keeps_the_nearer_of_two_surfaces():
    h = w = 32
    K, Ti, Tj, di, dj = _scene((h, w))
    roof = plane_depth(K, Tj, h, w, height=12.0)               # a second drone at j's pose sees a raised plane
    poses = _t(np.stack([Ti, Tj, Tj]))
    Ks = _t(np.stack([K, K, K]))
    depth = _t(np.stack([di, dj, roof]))
    ones = torch.ones(3, h, w, dtype=torch.bool)
    tag = torch.tensor([0.0, 1.0, 2.0])[:, None, None, None].expand(3, 1, h, w)
    both = splat_edges(tag, depth, ones, torch.tensor([[1, 2], [0, 0]]), poses, poses, Ks)
    ground = splat_edges(tag, depth, ones, torch.tensor([[1], [0]]), poses, poses, Ks)
    raised = splat_edges(tag, depth, ones, torch.tensor([[2], [0]]), poses, poses, Ks)
    g, rz = ground.z[0, 0].numpy(), raised.z[0, 0].numpy()
    gh, rh = ground.hit[0, 0].numpy(), raised.hit[0, 0].numpy()
    zb = both.z[0, 0].numpy()
    expect = np.where(gh & rh, np.minimum(g, rz), np.where(rh, rz, g))
    np.testing.assert_array_equal(both.hit[0, 0].numpy(), gh | rh)
    np.testing.assert_allclose(zb, expect, rtol=0)
    assert (rh & gh).sum() > 100
    assert (both.source[0].numpy()[rh] == 1).all()              # column 1 of edge_index: the raised plane
    assert (both.values[0, 0].numpy()[rh] == 2.0).all()
    lo, hi = window_range(plane_depth(K, Ti, h, w, height=12.0, pad=1), 1, pad=1)
    assert ((zb[rh] >= lo[rh] * (1 - 1e-4)) & (zb[rh] <= hi[rh] * (1 + 1e-4))).all()


def test_rigid_and_intrinsics_checks():
    T = _t(camera(**NEIGHBOUR))
    assert rigid_ok(T)
    bad = [T.clone() for _ in range(4)]
    bad[0][0, 3] = float("nan")
    bad[1][:3, :3] *= 1.2                                       # scaled: not a rotation
    bad[2][:3, 0] *= -1                                         # a reflection
    bad[3][3, 0] = 0.5
    assert not rigid_ok(torch.stack(bad)).any()
    K = _t(K_of(W, H))
    assert intrinsics_ok(K, (H, W))
    assert not intrinsics_ok(_t(K_of(2 * W, 2 * H)), (H, W))    # K of the full image for a stride-2 map
    assert not intrinsics_ok(_t(K_of(W, H)), (H // 2, W // 2))
    assert intrinsics_ok(scaled_intrinsics(_t(K_of(2 * W, 2 * H)), 2), (H, W))
    nan = K.clone()
    nan[0, 0] = float("nan")
    assert not intrinsics_ok(nan, (H, W))


@pytest.mark.parametrize("case", ["nan_sender", "non_rigid_sender", "nan_receiver", "k_mismatch", "empty",
                                  "self_loop", "outside"])
def test_bad_edges_contribute_nothing(case):
    h = w = 16
    K, Ti, Tj, di, dj = _scene((h, w))
    poses = np.stack([Ti, Tj])
    Ks = np.stack([K, K])
    ei = torch.tensor([[1], [0]])
    depth = _t(np.stack([di, dj]))
    if case == "nan_sender":
        poses[1, 0, 0] = np.nan
    elif case == "non_rigid_sender":
        poses[1, :3, :3] *= 1.5
    elif case == "nan_receiver":
        poses[0, 2, 3] = np.nan
    elif case == "k_mismatch":
        Ks[1] = K_of(2 * w, 2 * h)
    elif case == "empty":
        ei = torch.zeros(2, 0, dtype=torch.int64)
    elif case == "self_loop":
        ei = torch.tensor([[0, 1], [0, 1]])
    elif case == "outside":
        poses[1] = camera((0.0, 0.0, 40.0), 180.0, 30.0)       # looks up and backwards: nothing in i's view
    vals = torch.ones(2, 2, h, w)
    out = splat_edges(vals, depth, torch.ones(2, h, w, dtype=torch.bool), ei, _t(poses), _t(poses), _t(Ks))
    assert not out.hit.any()
    assert (out.values == 0).all() and (out.z == 0).all() and (out.source == -1).all()
    ok = edge_ok(ei, _t(poses), _t(poses), _t(Ks), (h, w))
    assert not ok.any() or case == "outside"
