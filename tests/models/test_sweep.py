"""``sweep``: its plane geometry against a numpy reprojection (swarmgen.flight.camera), its sampling
against a textured ground plane rendered analytically in two cameras, pose noise moving the samples by
the predicted pixels, bad input, bytes, the learned gate."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swarmgen.flight import camera
from swarmgen.models import POSE_BYTES, SwarmContext, build_model, map_bytes, message_edges
from swarmgen.models.sweep import GATE_OVERLAP, SweepFusion, inverse_depth_planes
from tests.models._graphs import complete

S = 8                   # stride of the fused map
SIZE = 192              # input resolution: maps of 24 x 24
FOV = 60.0
HEIGHT = 60.0           # metres above the ground plane z = 0; the receiver looks straight down


def cameras():
    """Receiver 0 looking straight down from 60 m; sender 1 offset 16 m east 5 m north, yawed 30 deg
    and pitched -80 deg; sender 2 looking at the horizon away from the receiver's ground patch."""
    pos = np.array([[0.0, 0.0, HEIGHT], [16.0, 5.0, HEIGHT], [0.0, 0.0, HEIGHT]])
    rot = camera.camera_rotation(np.array([0.0, 30.0, 180.0]), np.array([-90.0, -80.0, 30.0]), np.zeros(3))
    return camera.world_from_camera(pos, rot), camera.intrinsics(SIZE, SIZE, FOV)


def stride_pixels(h, w):
    """Full-resolution (u, v) of the centres of an h x w map at stride S (u' + 0.5 = (u + 0.5) / S)."""
    r, c = np.meshgrid(np.arange(h, dtype=np.float64), np.arange(w, dtype=np.float64), indexing="ij")
    return (c + 0.5) * S - 0.5, (r + 0.5) * S - 0.5


def texture(x, y):
    """(3, ...) smooth ground texture, wavelengths 40-55 m (>= 14 map pixels)."""
    return np.stack([np.sin(2 * np.pi * x / 40.0) * np.cos(2 * np.pi * y / 47.0),
                     np.cos(2 * np.pi * (x + y) / 55.0),
                     np.sin(2 * np.pi * (x - 0.5 * y) / 43.0 + 1.0)])


def render_ground(T, K, h, w):
    """Feature map (3, h, w) of the textured ground seen by camera T (numpy ray/plane intersection);
    NaN where the ray does not hit the ground in front of the camera."""
    u, v = stride_pixels(h, w)
    o, d, _ = camera.pixel_rays(K, T, v, u)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -o[..., 2] / d[..., 2]
    hit = o + s[..., None] * d
    out = texture(hit[..., 0], hit[..., 1])
    out[:, ~(s > 0)] = np.nan
    return out


def numpy_reprojection(T_dst, T_src, K, depth, h, w):
    """Sender map coordinates (u', v') (h*w, 2) and sender depth (h*w,) of each receiver map pixel on
    the fronto-parallel plane at planar ``depth``: back-project with K^-1, transform, project."""
    u, v = stride_pixels(h, w)
    ray = np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(h * w)])      # (3, hw), z = 1
    p_cam = depth * ray
    p_world = (T_dst[:3, :3] @ p_cam).T + T_dst[:3, 3]
    uv, z = camera.project(p_world, T_src, K)
    return (uv + 0.5) / S - 0.5, z


def context(poses, K, edge_index, pose_sent=None, overlap=None, edge_attr=None):
    m = poses.shape[0]
    p = torch.as_tensor(poses, dtype=torch.float32)
    return SwarmContext(edge_index, torch.zeros(m, dtype=torch.long), p,
                        p.clone() if pose_sent is None else torch.as_tensor(pose_sent, dtype=torch.float32),
                        torch.as_tensor(np.broadcast_to(K, (m, 3, 3)).copy(), dtype=torch.float32),
                        (SIZE, SIZE), overlap=overlap, edge_attr=edge_attr)


def sweep(**kw):
    torch.manual_seed(0)
    return SweepFusion(32, 32, 16, planes=kw.pop("planes", 4), near=kw.pop("near", 30.0), far=kw.pop("far", 120.0),
                       **kw)


def test_inverse_depth_planes_are_uniform_in_inverse_depth():
    inv = inverse_depth_planes(16, 10.0, 400.0).double().numpy()
    np.testing.assert_allclose(1 / inv[[0, -1]], [10.0, 400.0], rtol=1e-6)
    np.testing.assert_allclose(np.diff(inv), np.full(15, (1 / 400 - 1 / 10) / 15), rtol=1e-5)
    # the test scene's planes: 30, 40, 60, 120 m
    np.testing.assert_allclose(1 / inverse_depth_planes(4, 30.0, 120.0).double().numpy(), [30, 40, 60, 120],
                               rtol=1e-5)


def test_plane_coordinates_equal_a_numpy_reprojection():
    T, K = cameras()
    f = sweep()
    h = w = SIZE // S
    ctx = context(T[:2], K, torch.tensor([[1], [0]]))
    wp = f.warp(torch.zeros(2, 16, h, w), ctx)
    assert wp.pick.tolist() == [0] and wp.ok.tolist() == [True]
    for k, depth in enumerate((30.0, 40.0, 60.0, 120.0)):
        uv, z = numpy_reprojection(T[0], T[1], K, depth, h, w)
        assert (z > 0).all()
        np.testing.assert_allclose(wp.uv[0, k].double().numpy(), uv, atol=2e-3)


def test_sampling_the_true_plane_reproduces_the_receivers_view_and_a_wrong_plane_does_not():
    T, K = cameras()
    h = w = SIZE // S
    own, other = render_ground(T[0], K, h, w), render_ground(T[1], K, h, w)
    assert np.isfinite(own).all() and np.isfinite(other).all()
    f = sweep()
    maps = torch.zeros(2, 16, h, w)
    maps[1, :3] = torch.as_tensor(other, dtype=torch.float32)
    wp = f.warp(maps, context(T[:2], K, torch.tensor([[1], [0]])))
    truth = own.reshape(3, -1)
    # co-visible receiver pixels (numpy: they land within the sender's pixel centres)
    uv, _ = numpy_reprojection(T[0], T[1], K, HEIGHT, h, w)
    inner = (uv >= 0).all(1) & (uv[:, 0] <= w - 1) & (uv[:, 1] <= h - 1)
    assert 150 < inner.sum() < h * w                    # a real but partial overlap
    errors = {}
    for k, depth in enumerate((30.0, 40.0, 60.0, 120.0)):
        got = wp.samples[0, :3, k].double().numpy()
        ok = wp.valid[0, k].numpy() & inner
        errors[depth] = np.abs(got[:, ok] - truth[:, ok]).mean()
        if depth == HEIGHT:
            assert ok.sum() == inner.sum()
            assert np.abs(got[:, ok] - truth[:, ok]).max() < 0.1
    assert errors[HEIGHT] < 0.03, errors
    assert min(errors[d] for d in (30.0, 40.0, 120.0)) > 5 * errors[HEIGHT], errors
    assert min(errors[d] for d in (30.0, 40.0, 120.0)) > 0.1, errors


def test_validity_is_in_front_of_the_sender_and_inside_its_image():
    T, K = cameras()
    h = w = SIZE // S
    wp = sweep().warp(torch.zeros(3, 16, h, w), context(T, K, torch.tensor([[1, 2], [0, 0]])))
    for e, j in enumerate((1, 2)):
        for k, depth in enumerate((30.0, 40.0, 60.0, 120.0)):
            uv, z = numpy_reprojection(T[0], T[j], K, depth, h, w)
            inside = (z > 0) & (uv >= 0).all(1) & (uv[:, 0] <= w - 1) & (uv[:, 1] <= h - 1)   # pixel centres
            margin = np.minimum.reduce([uv[:, 0], w - 1 - uv[:, 0], uv[:, 1], h - 1 - uv[:, 1]])
            clear = np.abs(margin) > 1e-3                # not on the boundary itself (rounding)
            np.testing.assert_array_equal(wp.valid[e, k].numpy()[clear], inside[clear])
    assert wp.valid[0].any() and not wp.valid[1].any()   # drone 2 looks away: all its planes fall outside


def test_pose_noise_in_the_sent_pose_moves_the_samples_by_the_predicted_pixels():
    T, K = cameras()
    h = w = SIZE // S
    f = sweep()
    ei = torch.tensor([[1], [0]])
    base = f.warp(torch.zeros(2, 16, h, w), context(T[:2], K, ei))
    delta = 1.5                                         # metres along the sender's camera x axis
    noisy = T[:2].copy()
    noisy[1, :3, 3] += delta * T[1, :3, 0]
    moved = f.warp(torch.zeros(2, 16, h, w), context(T[:2], K, ei, pose_sent=noisy))
    for k, depth in enumerate((30.0, 40.0, 60.0, 120.0)):
        _, z = numpy_reprojection(T[0], T[1], K, depth, h, w)   # the point's depth in the true sender camera
        du = (moved.uv[0, k] - base.uv[0, k]).double().numpy()
        # the receiver believes the sender 1.5 m to its right: the point appears f' * delta / z to the left
        np.testing.assert_allclose(du[:, 0], -(K[0, 0] / S) * delta / z, rtol=1e-3, atol=2e-3)
        np.testing.assert_allclose(du[:, 1], 0.0, atol=2e-3)
    # the receiver's own pose estimate moves it the other way (it is used, the true pose is not)
    own_noisy = T[:2].copy()
    own_noisy[0, :3, 3] += delta * T[0, :3, 0]
    other = f.warp(torch.zeros(2, 16, h, w), SwarmContext(ei, torch.zeros(2, dtype=torch.long),
                                                          torch.as_tensor(own_noisy, dtype=torch.float32),
                                                          torch.as_tensor(T[:2], dtype=torch.float32),
                                                          torch.as_tensor(np.stack([K, K]), dtype=torch.float32),
                                                          (SIZE, SIZE)))
    assert (other.uv - base.uv).abs().amax() > 0.1


def scene_maps(m=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    h = w = SIZE // S
    return torch.randn(m, 32, h, w, generator=g), torch.randn(m, 32, h, w, generator=g)


def fused(f, own, sent, ctx):
    with torch.no_grad():
        return f.fuse_map(own, sent, ctx)


def test_output_is_zero_where_no_neighbour_contributes_and_depends_on_the_neighbour():
    T, K = cameras()
    f = sweep().eval()
    own, sent = scene_maps()
    ei = torch.tensor([[1, 2], [0, 0]])
    out = fused(f, own, sent, context(T, K, ei))
    wp = f.warp(torch.zeros(3, 16, *own.shape[2:]), context(T, K, ei))
    seen = wp.valid.any(dim=1).any(dim=0).reshape(own.shape[2:])        # receiver 0's pixels with a sample
    assert seen.any() and not seen.all()
    assert (out[0][:, ~seen] == 0).all() and (out[0][:, seen].abs().sum(0) > 0).all()
    assert (out[1:] == 0).all()                                        # drones 1, 2 receive nothing
    sent2 = sent.clone()
    sent2[1] += 1.0
    assert (fused(f, own, sent2, context(T, K, ei))[0] - out[0]).abs().amax() > 1e-3
    sent3 = sent.clone()
    sent3[2] += 1.0                                                     # drone 2's planes all fall outside
    torch.testing.assert_close(fused(f, own, sent3, context(T, K, ei)), out, rtol=0, atol=0)


def bad_pose(kind):
    T, _ = cameras()
    p = T[1].copy()
    if kind == "nan":
        p[0, 3] = np.nan
    elif kind == "scaled":
        p[:3, :3] *= 1.1
    elif kind == "reflected":
        p[:3, 0] *= -1
    elif kind == "bottom":
        p[3, 0] = 0.5
    return p


@pytest.mark.parametrize("kind", ["nan", "scaled", "reflected", "bottom"])
def test_a_bad_sent_pose_makes_that_neighbour_ignored(kind):
    T, K = cameras()
    T4 = np.concatenate([T, T[1:2]])                                    # drone 3: a copy of drone 1
    T4[3, :3, 3] += 3.0
    f = sweep().eval()
    own, sent = scene_maps(4)
    ei = torch.tensor([[1, 3], [0, 0]])
    sent_poses = T4.copy()
    sent_poses[1] = bad_pose(kind)
    out = fused(f, own, sent, context(T4, K, ei, pose_sent=sent_poses))
    assert torch.isfinite(out).all()
    alone = fused(f, own, sent, context(T4, K, torch.tensor([[3], [0]])))
    torch.testing.assert_close(out, alone, rtol=1e-5, atol=1e-5)
    assert f.warp(sent[:, :16], context(T4, K, ei, pose_sent=sent_poses)).ok.tolist() == [False, True]


def test_a_bad_receiver_pose_or_k_gets_no_neighbour_and_a_bad_sender_k_is_ignored():
    T, K = cameras()
    f = sweep().eval()
    own, sent = scene_maps()
    ei = torch.tensor([[1, 0], [0, 1]])
    own_poses = T.copy()
    own_poses[0, 2, 2] = np.nan
    ctx = context(T, K, ei)
    ctx.pose_own = torch.as_tensor(own_poses, dtype=torch.float32)
    out = fused(f, own, sent, ctx)
    assert torch.isfinite(out).all() and (out[0] == 0).all()
    for bad in (np.nan, -5.0):
        ctx = context(T, K, ei)
        ctx.intrinsics[1, 0, 0] = bad                                   # drone 1's K: its message and its view
        out = fused(f, own, sent, ctx)
        assert torch.isfinite(out).all() and (out[:2] == 0).all()
    ctx = context(T, K, ei)
    ctx.intrinsics[1, 0, 2] = SIZE + 10.0                               # principal point outside the image
    assert f.warp(sent[:, :16], ctx).ok.tolist() == [False, False]


def test_an_empty_neighbour_set_gives_zero_and_finite_gradients():
    T, K = cameras()
    f = sweep().train()
    own, sent = scene_maps()
    own.requires_grad_(True)
    for ei in (torch.zeros(2, 0, dtype=torch.long), torch.tensor([[0, 1, 2], [0, 1, 2]])):   # none / self-loops
        out = f.fuse_map(own, sent, context(T, K, ei))
        assert (out == 0).all()
        out.sum().backward()
        assert torch.isfinite(own.grad).all()


def test_feature_maps_that_do_not_match_the_image_size_are_a_value_error():
    T, K = cameras()
    own, sent = scene_maps()
    with pytest.raises(ValueError, match="do not match images of"):
        sweep().fuse_map(own[..., :-1], sent[..., :-1], context(T, K, complete(3)))


@pytest.mark.parametrize("compression", ["none", "fp16", "int8"])
def test_message_bytes_are_the_bytes_of_the_map_really_sent(compression, monkeypatch):
    from swarmgen.models import messages

    T, K = cameras()
    f = sweep(channels=12)
    f.set_compression(compression)
    seen = []
    real = messages.encode

    def spy(x, mode):
        out = real(x, mode)
        seen.append((x.detach().clone(), mode))
        return out

    monkeypatch.setattr(messages, "encode", spy)
    own, sent = scene_maps()
    fused(f, own, sent, context(T, K, complete(3)))
    (x, mode), = seen
    assert x.shape == (3, 12 * 24 * 24) and mode == compression
    per_row = {"none": x[0].float().numel() * x.float().element_size(),
               "fp16": x[0].to(torch.float16).numel() * 2, "int8": x[0].numel() + 4}[compression]
    assert f.message_bytes() == per_row + POSE_BYTES == map_bytes(12, 24, 24, compression)
    assert map_bytes(16, 12, 12, "none") == 9244 and map_bytes(16, 12, 12, "fp16") == 4636


def gated(overlap=None, train=False):
    """A gated sweep and three drones looking down near each other (each sees the others' ground)."""
    T, K = cameras()
    T[2] = camera.world_from_camera(np.array([-10.0, 8.0, HEIGHT]), camera.camera_rotation(10.0, -90.0, 0.0))
    f = sweep(gate=True)
    f.train(train)
    own, sent = scene_maps()
    ei = complete(3)
    ctx = context(T, K, ei, overlap=overlap, edge_attr=torch.randn(ei.shape[1], 10))
    return f, own, sent, ctx


def test_gate_mask_drops_low_scoring_messages_at_eval_and_they_cost_no_bytes():
    f, own, sent, ctx = gated()
    # edges of complete(3): 1->0, 2->0, 0->1, 2->1, 0->2, 1->2; the gate is made to read edge_attr[:, 0]
    ctx.edge_attr[:, 0] = torch.tensor([1.0, -1.0, -1.0, -1.0, 1.0, 1.0])
    with torch.no_grad():
        first, last = f.gate[0], f.gate[-1]
        first.weight.zero_(), first.bias.zero_(), last.weight.zero_()
        first.weight[0, 2 * 16] = 1.0
        first.bias[0] = 5.0                             # hidden 0 = edge_attr[:, 0] + 5 (> 0)
        last.weight[0, 0] = 10.0
        last.bias.fill_(-50.0)                          # logit = 10 edge_attr[:, 0]
    out = fused(f, own, sent, ctx)
    mask = f.last_edge_mask
    assert mask.dtype == torch.bool and mask.tolist() == [True, False, False, False, True, True]
    assert (f.last_gate >= 0.5).tolist() == mask.tolist()
    assert int(message_edges(ctx.edge_index[:, mask], None, 1)) == 3     # what evaluate counts: 3 messages
    assert (out[1] == 0).all() and (out[0] != 0).any() and (out[2] != 0).any()   # 1 receives nothing
    sent2 = sent.clone()
    sent2[2] += 1.0                                     # drone 2's messages are all dropped: never used
    torch.testing.assert_close(fused(f, own, sent2, ctx), out, rtol=0, atol=0)
    sent1 = sent.clone()
    sent1[1] += 1.0                                     # drone 1's message to drone 2 is sent: it is used
    assert (fused(f, own, sent1, ctx)[2] - out[2]).abs().amax() > 1e-4
    with torch.no_grad():
        last.bias.fill_(50.0)                           # the gate open: every message counts
    opened = fused(f, own, sent, ctx)
    assert f.last_edge_mask.all() and (opened[1] != 0).any()
    assert (fused(f, own, sent2, ctx)[0] - opened[0]).abs().amax() > 1e-4
    assert f.gate_request_bytes() == 4 * 16


def test_gate_in_training_weights_all_messages_and_its_loss_needs_the_overlap():
    f, own, sent, ctx = gated(train=True)
    f.fuse_map(own, sent, ctx)
    assert f.last_edge_mask is None and f.aux_loss() is None
    overlap = torch.tensor([0.0, 0.5, 0.3, 0.01, 0.0, 0.9])
    f, own, sent, ctx = gated(overlap=overlap, train=True)
    f.fuse_map(own, sent, ctx)
    aux = f.aux_loss()
    g = f.last_gate.double()
    target = (overlap > GATE_OVERLAP).double()
    expect = -(target * torch.log(g) + (1 - target) * torch.log(1 - g)).mean()
    torch.testing.assert_close(aux.double(), expect, rtol=1e-5, atol=1e-6)
    aux.backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in f.gate.parameters())
    assert f.gate[0].weight.grad.abs().sum() > 0


def test_a_gate_on_a_fusion_without_one_is_a_value_error():
    with pytest.raises(ValueError, match="has no learned gate"):
        build_model("gat", 3, hidden=16, heads=2, out_dim=8, options={"gate": True})
    net = build_model("sweep", 3, hidden=16, heads=2, out_dim=8, options={"gate": True, "planes": 5})
    assert net.fusion.gate is not None and net.fusion.planes == 5


@pytest.mark.parametrize("kwargs, message", [
    ({"planes": 1}, "planes must be an integer >= 2"),
    ({"near": 50.0, "far": 10.0}, "0 < near < far"),
    ({"stride": 32}, "stride must be one of"),
    ({"channels": 0}, "channels must be a positive integer"),
])
def test_bad_sweep_options_are_one_line_value_errors(kwargs, message):
    with pytest.raises(ValueError, match=message) as e:
        SweepFusion(32, 32, 16, **kwargs)
    assert "\n" not in str(e.value)
