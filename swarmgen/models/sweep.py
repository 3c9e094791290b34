r"""``sweep``: plane-sweep fusion of the neighbours' feature maps, aligned by the communicated poses.

A fusion of kind ``map`` (``swarmgen.models.model``): SwarmNet adds its output to the
encoder skip at ``stride`` (8 by default: C = 32 channels at h x w = H/8 x W/8), so both
decoders see it; its vector path is ``none``'s MLP (it subclasses :class:`NoFusion`).

**The message.**  Each drone j projects its skip map from the view it sent by a 1x1
convolution to C_msg channels (``channels``, 16) and sends that map, C_msg x h x w
elements at the sent dtype (``compression``: float32, fp16 or int8), with its pose
estimate: ``swarmgen.models.messages.map_bytes`` (9244 bytes at 96 x 96 input, 4636 in
fp16).

**Depth hypotheses.**  D = ``planes`` (16) fronto-parallel planes in the receiver's
camera, uniform in inverse depth between ``near`` and ``far`` (10 and 400 m)::

    1/d_k = 1/near + (1/far - 1/near) k / (D - 1),   k = 0 .. D-1   (k = 0 nearest)

**Warping** (per directed edge j -> i of ``ctx.edge_index``, self-loops ignored).  At
the stride both cameras' intrinsics are ``scaled_intrinsics(K, s)`` (pixel centres
``u' + 0.5 = (u + 0.5) / s``); the relative pose is the *communicated* one,
``T_ji = pose_sent[j]^-1 @ pose_own[i]`` (world_from_camera matrices, OpenCV axes), so
a CommModel's pose noise, latency and loss act on it.  Receiver pixel (u, v) on plane
k is the point ``X_i = d_k K_i^-1 (u, v, 1)`` (planar depth d_k), in j's camera
``X_j = R_ji X_i + t_ji``, at pixel ``(u_j, v_j) = (K_j X_j)_{xy} / z_j`` -- the plane's
homography ``K_j (R_ji + t_ji n^T / d_k) K_i^-1`` with n = (0, 0, 1), applied pixel by
pixel.  The sender's message is sampled there with ``grid_sample`` (bilinear,
``align_corners=False``: x_norm = (2 u_j + 1) / w - 1).  A sample is valid when
z_j > Z_MIN (in front of the sender) and (u_j, v_j) lies within the sender's
pixel centres, [0, w - 1] x [0, h - 1] (so bilinear sampling reads only real pixels);
an invalid sample is read far outside the map, where zero padding makes it exactly 0.

**Aggregation** (MVSNet's variance cost, with the receiver as the reference view).  Per
receiver i, plane k, pixel p, over its neighbours' valid samples f_j (C_msg) with weight
w_j (1, or the gate g_ij), and the receiver's own projected features f_i (the same 1x1
convolution of its own skip, not sent)::

    n      = sum_j w_j                                  (weighted count, 0 = no neighbour)
    mean   = sum_j w_j f_j / max(n, 1)                  neighbours' mean
    var    = (f_i^2 + sum_j w_j f_j^2) / (1 + n) - ((f_i + sum_j w_j f_j) / (1 + n))^2
    cost   = [var, f_i * mean, n]                       (2 C_msg + 1 channels)

(sums by ``index_add`` over the edges' receivers).  A small 3-D convolution (1x1x1 to 8
channels, ReLU, 3x3x3 to 1) scores each plane from the cost volume (M, 2 C_msg + 1, D,
h, w); planes with n = 0 score -inf; one more score, from f_i alone (1x1 convolution),
stands for "no neighbour explains this pixel".  A softmax over the D + 1 scores gives
p_k and p_own, and the fused channels are::

    F    = sum_k p_k mean_k               (C_msg) expected neighbour features
    idep = sum_k p_k (1/d_k) / (1/near)   expected inverse depth, in units of 1/near
    conf = sum_k p_k = 1 - p_own
    vis  = fraction of planes with n > 0

projected to C skip channels by a 1x1 convolution: output (M, C, h, w), exactly 0 at
pixels where no neighbour contributes on any plane.

**Bad input** (the message of that neighbour is ignored: its samples are invalid, so the
receiver keeps its own prediction there; the output stays finite): a sender whose
``pose_sent`` is not finite or not rigid (|R^T R - I| or |det R - 1| or the bottom row
off by more than RIGID_TOL), a K that is not finite, has f <= 0, a last row other than
(0, 0, 1) or a principal point outside its image; a neighbour whose planes all fall
behind it or outside its image.  A receiver whose own pose or K is bad gets no
neighbour at all.  An empty neighbour set gives 0.  A feature map whose size is not
``ctx.image_size / stride`` is a ValueError.

**Gate** (``gate=True``): g_ij = sigmoid(MLP([mean_hw msg_j, mean_hw f_i, edge_attr_ij]))
(C_msg + C_msg + 10 -> 32 -> 1) weights the neighbour's samples (w_j = g_ij).  In eval
mode a message with g_ij < 0.5 is not sent: ``last_edge_mask`` (E,) bool is False for
it (self-loops True), and its samples get weight 0.  The gate needs the sender's pooled
message before the map (``gate_request_bytes()``: C_msg float32 per directed edge).
``aux_loss()`` = binary cross-entropy of g_ij against ``ctx.overlap > GATE_OVERLAP``
(the stored co-visibility) when the context has ``overlap``, else None.

Cost: E x D x h x w samples of C_msg channels (E directed edges), linear in edges and in
planes.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from .context import SwarmContext, scaled_intrinsics
from .encoder import SKIP_CHANNELS, STRIDES
from .graph_fusion import NoFusion
from .messages import FP32_BYTES
from .pose import EDGE_DIM
from .registry import register_fusion

#: metres: a sample must lie this far in front of the sender's camera
Z_MIN = 1e-3
#: tolerance of the rigid-pose check (orthonormality, det, bottom row)
RIGID_TOL = 1e-3
#: overlap above which a neighbour counts as co-visible for the gate's supervision
GATE_OVERLAP = 0.02


def inverse_depth_planes(planes: int, near: float, far: float) -> torch.Tensor:
    """(planes,) float32 1/m: 1/d_k uniform from 1/near (k = 0) to 1/far (module docstring)."""
    k = torch.arange(planes, dtype=torch.float64) / (planes - 1)
    return (1.0 / near + (1.0 / far - 1.0 / near) * k).float()


def rigid_poses(T: torch.Tensor, tol: float = RIGID_TOL) -> torch.Tensor:
    """(M,) bool: world_from_camera matrices T (M, 4, 4) that are finite rigid transforms."""
    finite = torch.isfinite(T).all(dim=(1, 2))
    eye = torch.eye(4, dtype=T.dtype, device=T.device)
    T0 = torch.where(finite[:, None, None], T, eye)
    R = T0[:, :3, :3]
    orth = (R.transpose(1, 2) @ R - eye[:3, :3]).abs().amax(dim=(1, 2)) <= tol
    det = (torch.linalg.det(R) - 1.0).abs() <= tol
    bottom = (T0[:, 3] - eye[3]).abs().amax(dim=1) <= tol
    return finite & orth & det & bottom


def good_intrinsics(K: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """(M,) bool: pinhole K (M, 3, 3) that are finite, f > 0, last row (0, 0, 1), principal
    point inside an image of ``size`` (H, W)."""
    h, w = size
    finite = torch.isfinite(K).all(dim=(1, 2))
    K0 = torch.nan_to_num(K)
    last = (K0[:, 2] - K0.new_tensor([0.0, 0.0, 1.0])).abs().amax(dim=1) <= 1e-6
    focal = (K0[:, 0, 0] > 0) & (K0[:, 1, 1] > 0)
    inside = (K0[:, 0, 2] >= -0.5) & (K0[:, 0, 2] <= w - 0.5) & (K0[:, 1, 2] >= -0.5) & (K0[:, 1, 2] <= h - 0.5)
    return finite & last & focal & inside


def relative_poses(pose_src: torch.Tensor, pose_dst: torch.Tensor) -> torch.Tensor:
    """(E, 4, 4) float32 ``src_from_dst = pose_src^-1 @ pose_dst`` of rigid world_from_camera
    matrices (E, 4, 4), computed in float64 (world coordinates are hundreds of metres)."""
    a, b = pose_src.double(), pose_dst.double()
    R, t = a[:, :3, :3], a[:, :3, 3:]
    inv = torch.zeros_like(a)
    inv[:, :3, :3] = R.transpose(1, 2)
    inv[:, :3, 3:] = -R.transpose(1, 2) @ t
    inv[:, 3, 3] = 1.0
    return (inv @ b).float()


def plane_coordinates(K_dst: torch.Tensor, K_src: torch.Tensor, src_from_dst: torch.Tensor,
                      inv_depth: torch.Tensor, size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Where each receiver pixel lands in the sender's map on each plane.

    K_dst, K_src  : (E, 3, 3) float32, receiver's and sender's K at the map's resolution
    src_from_dst  : (E, 4, 4) float32, receiver camera -> sender camera (rigid)
    inv_depth     : (D,) float32 1/m, the planes' inverse planar depths in the receiver
    size          : (h, w) of both maps
    returns (uv (E, D, h*w, 2) float32 sender pixel coordinates (u right, v down),
             z (E, D, h*w) float32 metres, planar depth in the sender's camera);
    pixel p = r * w + c of the receiver is (u, v) = (c, r).
    """
    h, w = size
    dev = K_dst.device
    v, u = torch.meshgrid(torch.arange(h, device=dev, dtype=torch.float32),
                          torch.arange(w, device=dev, dtype=torch.float32), indexing="ij")
    pix = torch.stack([u.reshape(-1), v.reshape(-1), torch.ones(h * w, device=dev)])       # (3, hw)
    rays = torch.linalg.solve(K_dst, pix.expand(K_dst.shape[0], 3, h * w))              # (E, 3, hw), z = 1
    R, t = src_from_dst[:, :3, :3], src_from_dst[:, :3, 3]
    Rr = R @ rays                                                                        # (E, 3, hw)
    X = (1.0 / inv_depth)[None, :, None, None] * Rr[:, None] + t[:, None, :, None]       # (E, D, 3, hw)
    p = torch.einsum("eab,edbn->edan", K_src, X)                                         # (E, D, 3, hw)
    z = X[:, :, 2]
    safe = torch.where(z.abs() > 1e-12, p[:, :, 2], torch.ones_like(z))
    uv = torch.stack([p[:, :, 0] / safe, p[:, :, 1] / safe], dim=-1)                      # (E, D, hw, 2)
    return uv, z


def sample_planes(maps_src: torch.Tensor, uv: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Sample each edge's sender map where :func:`plane_coordinates` put the receiver's pixels.

    maps_src : (E, C, h, w) the sender's map of each edge
    uv, z    : (E, D, n, 2), (E, D, n) of :func:`plane_coordinates` (n receiver pixels)
    returns (samples (E, C, D, n) float32, 0 where invalid; valid (E, D, n) bool: in
             front of the sender (z > Z_MIN) and within its pixel centres [0, w-1] x [0, h-1])
    """
    h, w = maps_src.shape[2:]
    if maps_src.shape[0] == 0:
        return maps_src.new_zeros(0, maps_src.shape[1], *z.shape[1:]).float(), z.new_zeros(z.shape, dtype=torch.bool)
    u, v = uv[..., 0], uv[..., 1]
    valid = (z > Z_MIN) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)           # NaN compares False
    grid = torch.stack([(2.0 * u + 1.0) / w - 1.0, (2.0 * v + 1.0) / h - 1.0], dim=-1)   # (E, D, hw, 2)
    # invalid samples read far outside the map: zero padding makes them exactly 0
    grid = grid.masked_fill(~valid[..., None], -4.0)
    return F.grid_sample(maps_src.float(), grid, mode="bilinear", padding_mode="zeros",
                         align_corners=False), valid                                      # (E, C, D, hw)


class Warp(NamedTuple):
    """What :meth:`SweepFusion.warp` gives for the E' directed non-self edges of ``ctx.edge_index``.

    pick    (E',) int64 their columns in ``ctx.edge_index``;  src, dst (E',) sender, receiver
    ok      (E',) bool: both poses rigid and finite, both K good
    uv      (E', D, h*w, 2) float32 sender pixel of each receiver pixel on each plane
    samples (E', C, D, h*w) float32 the sender's map there (0 where the sample falls outside it)
    valid   (E', D, h*w) bool: ``ok``, in front of the sender, inside its image (only these count)
    """

    pick: torch.Tensor
    src: torch.Tensor
    dst: torch.Tensor
    ok: torch.Tensor
    uv: torch.Tensor
    samples: torch.Tensor
    valid: torch.Tensor


@register_fusion("sweep", rank=6)
class SweepFusion(NoFusion):
    """Plane-sweep feature-map fusion (module docstring).

    fuse_map(fmap_own (M, C, h, w), fmap_sent (M, C, h, w), ctx: SwarmContext) -> (M, C, h, w),
    C = SKIP_CHANNELS at ``stride``; ``forward`` (the vector path) is ``none``'s.
    """

    kind = "map"
    communicates = True
    sends_pose = True
    options = ("planes", "near", "far", "stride", "channels", "gate")

    def __init__(self, in_dim: int, hidden: int, out_dim: int, *, planes: int = 16, near: float = 10.0,
                 far: float = 400.0, stride: int = 8, channels: int = 16, gate: bool = False, **_: object) -> None:
        super().__init__(in_dim, hidden, out_dim)
        if isinstance(planes, bool) or not isinstance(planes, int) or planes < 2:
            raise ValueError(f"sweep planes must be an integer >= 2, got {planes!r}")
        if not (isinstance(near, (int, float)) and isinstance(far, (int, float)) and 0 < near < far < float("inf")):
            raise ValueError(f"sweep near and far must be metres with 0 < near < far, got near {near!r}, far {far!r}")
        if stride not in STRIDES[:-1]:
            raise ValueError(f"sweep stride must be one of {', '.join(map(str, STRIDES[:-1]))}, got {stride!r}")
        if isinstance(channels, bool) or not isinstance(channels, int) or channels < 1:
            raise ValueError(f"sweep channels must be a positive integer, got {channels!r}")
        skip = SKIP_CHANNELS[STRIDES.index(stride)]
        self.stride, self.planes, self.near, self.far, self.channels = stride, planes, float(near), float(far), channels
        self.register_buffer("inv_depth", inverse_depth_planes(planes, near, far), persistent=False)
        self.send_proj = nn.Conv2d(skip, channels, 1)
        self.score = nn.Sequential(nn.Conv3d(2 * channels + 1, 8, 1), nn.ReLU(inplace=True),
                                   nn.Conv3d(8, 1, 3, padding=1))
        self.own_score = nn.Conv2d(channels, 1, 1)
        self.out = nn.Conv2d(channels + 3, skip, 1)
        self.gate = (nn.Sequential(nn.Linear(2 * channels + EDGE_DIM, 32), nn.ReLU(inplace=True), nn.Linear(32, 1))
                     if gate else None)
        self.last_edge_mask = None
        self.last_gate = None
        self._aux = None

    def aux_loss(self):
        """The gate's BCE against ``ctx.overlap > GATE_OVERLAP`` of the last forward, or None."""
        return self._aux

    def gate_request_bytes(self) -> int:
        """Bytes each directed edge exchanges before the map when the gate is on (the sender's
        pooled message, C_msg float32); 0 without a gate."""
        return FP32_BYTES * self.channels if self.gate is not None else 0

    def warp(self, maps: torch.Tensor, ctx: SwarmContext) -> Warp:
        """Sample each neighbour's map ``maps`` (M, C, h, w) (the messages as received) at every
        receiver pixel and plane (the geometry of the module docstring, from ``ctx``'s
        communicated poses and K).  Self-loops are skipped; an edge whose sender or
        receiver has a bad pose or K has ``ok`` False and no valid sample."""
        m, _, h, w = maps.shape
        H, W = ctx.image_size
        src, dst = ctx.edge_index
        pick = (src != dst).nonzero().flatten()                                    # the messages among the edges
        src, dst = src[pick], dst[pick]
        with torch.autocast(maps.device.type, enabled=False):
            K = ctx.intrinsics.float()
            ok_k = good_intrinsics(K, (H, W))
            ok_own = rigid_poses(ctx.pose_own.float()) & ok_k
            ok_sent = rigid_poses(ctx.pose_sent.float()) & ok_k
            ok = ok_own[dst] & ok_sent[src]                                        # (E',)
            eye4 = torch.eye(4, device=K.device)
            pose_own = torch.where(ok_own[:, None, None], ctx.pose_own.float(), eye4)
            pose_sent = torch.where(ok_sent[:, None, None], ctx.pose_sent.float(), eye4)
            fallback = torch.tensor([[1.0, 0.0, (W - 1) / 2], [0.0, 1.0, (H - 1) / 2], [0.0, 0.0, 1.0]],
                                    device=K.device)
            Ks = scaled_intrinsics(torch.where(ok_k[:, None, None], K, fallback), self.stride)
            rel = relative_poses(pose_sent[src], pose_own[dst])
            uv, z = plane_coordinates(Ks[dst], Ks[src], rel, self.inv_depth, (h, w))
            samples, valid = sample_planes(maps[src].float(), uv, z)
        valid = valid & ok[:, None, None]        # a bad edge's samples are finite (identity geometry), unweighted
        return Warp(pick, src, dst, ok, uv, samples, valid)

    def fuse_map(self, fmap_own: torch.Tensor, fmap_sent: torch.Tensor, ctx: SwarmContext) -> torch.Tensor:
        m, c, h, w = fmap_own.shape
        H, W = ctx.image_size
        if (h * self.stride, w * self.stride) != (H, W) or fmap_sent.shape != fmap_own.shape:
            raise ValueError(f"sweep: feature maps {tuple(fmap_own.shape)} / {tuple(fmap_sent.shape)} do not match "
                             f"images of {(H, W)} at stride {self.stride}")
        log = self.log
        log.clear()
        self.last_edge_mask, self.last_gate, self._aux = None, None, None
        msg = self.send_proj(fmap_sent)                                            # (M, Cm, h, w) what j computes
        sent = log.send(msg.reshape(m, -1), self.compression).reshape(msg.shape)  # what arrives
        own = self.send_proj(fmap_own)                                             # (M, Cm, h, w) kept at i
        cm, d, hw = self.channels, self.planes, h * w
        wp = self.warp(sent, ctx)
        pick, src, dst = wp.pick, wp.src, wp.dst
        dev = fmap_own.device
        with torch.autocast(dev.type, enabled=False):
            weight = torch.ones(pick.numel(), device=dev)                          # (E',)
            if self.gate is not None and pick.numel():
                ea = ctx.edge_attr
                if ea is None:
                    raise ValueError("sweep gate: the context has no edge_attr (SwarmNet fills it in)")
                feat = torch.cat([sent.float().mean(dim=(2, 3))[src], own.float().mean(dim=(2, 3))[dst],
                                  torch.nan_to_num(ea[pick].float(), nan=0.0, posinf=0.0, neginf=0.0)], dim=1)
                logit = self.gate(torch.where(wp.ok[:, None], feat, torch.zeros_like(feat)))[:, 0]   # (E',)
                g = torch.sigmoid(logit)
                self.last_gate = g.detach()
                if ctx.overlap is not None:
                    target = (ctx.overlap[pick].float() > GATE_OVERLAP).float()
                    self._aux = F.binary_cross_entropy_with_logits(logit, target)
                if not self.training:
                    keep = g >= 0.5
                    mask = torch.ones(ctx.edge_index.shape[1], dtype=torch.bool, device=dev)
                    mask[pick] = keep
                    self.last_edge_mask = mask
                    g = g * keep
                weight = g
            wv = wp.valid.float() * weight[:, None, None]                          # (E', D, hw)
            fw = wp.samples * wv[:, None]                                          # (E', Cm, D, hw)
            s1 = torch.zeros(m, cm, d, hw, device=dev).index_add_(0, dst, fw)
            s2 = torch.zeros(m, cm, d, hw, device=dev).index_add_(0, dst, wp.samples * fw)
            n = torch.zeros(m, d, hw, device=dev).index_add_(0, dst, wv)
            f_own = own.float().reshape(m, cm, 1, hw)
            mean = s1 / n.clamp_min(1.0)[:, None]
            n_all = (1.0 + n)[:, None]
            var = ((f_own ** 2 + s2) / n_all - ((f_own + s1) / n_all) ** 2).clamp_min(0.0)
            cost = torch.cat([var, f_own * mean, n[:, None]], dim=1).reshape(m, 2 * cm + 1, d, h, w)
        seen = (n > 0).reshape(m, d, h, w)                                         # (M, D, h, w)
        score = self.score(cost)[:, 0].float().masked_fill(~seen, float("-inf"))
        p = torch.softmax(torch.cat([score, self.own_score(own).float()], dim=1), dim=1)[:, :d]   # (M, D, h, w)
        fused = torch.einsum("mdhw,mcdhw->mchw", p, mean.reshape(m, cm, d, h, w))
        idep = (p * (self.inv_depth / self.inv_depth[0])[None, :, None, None]).sum(1, keepdim=True)
        conf = p.sum(1, keepdim=True)
        vis = seen.float().mean(1, keepdim=True)
        out = self.out(torch.cat([fused, idep, conf, vis], dim=1))
        contributes = seen.any(dim=1, keepdim=True)
        return torch.where(contributes, out, torch.zeros_like(out))
