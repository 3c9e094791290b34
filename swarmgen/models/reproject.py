r"""Moving per-pixel values from one drone's view into another's: backproject, transform, project, splat.

Pure torch, batched over the E directed edges j -> i of a swarm graph: edge e carries
sender j's per-pixel values with a depth map, and receiver i wants them in its own
pixel grid.  For every sender pixel (row r, col c), centre (u, v) = (c, r)
(``swarmgen.flight.camera``: OpenCV camera axes, ``world_from_camera`` (4, 4)), with
planar depth d (metres, the camera-frame z)::

    p_j = d * K_j^-1 [u, v, 1]^T                         (backproject, sender camera frame)
    p_i = R_ij p_j + t_ij,  [R_ij | t_ij] = (world_from_cam_i)^-1 world_from_cam_j
    [u', v'] = (K_i p_i)_xy / z_i,  z_i = (p_i)_z        (project, receiver pixels; planar depth z_i)

composed per edge into one 3 x 3 matrix and a vector (:func:`pixel_transfer`:
``q = d K_i R_ij K_j^-1 [u, v, 1]^T + K_i t_ij``, then u' = q_0 / q_2, v' = q_1 / q_2,
z_i = q_2), applied elementwise to the pixel grid, so no per-pixel point cloud is kept.
Cost: O(E h w) time and memory for E edges of h x w pixels (a few dozen passes over the
E h w source pixels, one scatter per z-buffer), values gathered per sender only for the
winning pixels.

Forward splatting then writes each sender pixel into the receiver pixel nearest to
(u', v') (the pixel (floor(v' + 0.5), floor(u' + 0.5)), whose square [c - 0.5, c + 0.5)
x [r - 0.5, r + 0.5) holds the point) with a z-buffer over *all* incoming edges of that
receiver: per receiver pixel the smallest z_i wins (the surface in front), so a
neighbour's view of a wall hides the street behind it, and two neighbours seeing the
same point do not double it.  The z-buffer is one ``scatter_reduce(amin)`` on the
linear pixel index ``receiver * H * W + row * W + col``; the winners are the sources
whose z equals their pixel's minimum (an exact tie, e.g. the same point in two
identical messages, goes to the larger source index so the result is deterministic).
The splatted values are gathered from the winners by indexing, so they stay
differentiable in the values (nearest-pixel placement itself has no gradient).

A source pixel contributes nothing (never NaN) where its depth is not finite or <= 0,
its point lands behind or too close to the receiver (z_i <= ``z_min``), or outside the
receiver's image.  A whole edge contributes nothing where :func:`edge_ok` is False:
either pose not finite or not rigid (:func:`rigid_ok`), or either K not fitting its
image (:func:`intrinsics_ok`), or a self-loop (a drone's own pixels never travel).
"""

from __future__ import annotations

from typing import NamedTuple

import torch

#: rigidity tolerance on |R^T R - I| (max element) and |det R - 1|, and on the last row [0, 0, 0, 1]
RIGID_TOL = 1e-3
#: metres: receiver-frame depth at or below this is behind / at the camera centre, never splatted
Z_MIN = 1e-3


class Splat(NamedTuple):
    """What :func:`splat` returns, at the receiver resolution (M receivers, H x W).

    values : (M, C, H, W), the winning source pixel's values (0 where no hit), differentiable in the values
    z      : (M, 1, H, W) metres, receiver-frame planar depth of the winner (0 where no hit), with the
             gradient of the z given to :func:`splat`
    hit    : (M, 1, H, W) bool, a source pixel landed here
    source : (M, H, W) int64, the winning edge e (index into the E edges), -1 where no hit
    """

    values: torch.Tensor
    z: torch.Tensor
    hit: torch.Tensor
    source: torch.Tensor


def pixel_centres(h: int, w: int, *, device=None, dtype=torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """(u, v), each (h, w): continuous coordinates of the pixel centres, u = column, v = row."""
    v, u = torch.meshgrid(torch.arange(h, device=device, dtype=dtype), torch.arange(w, device=device, dtype=dtype),
                          indexing="ij")
    return u, v


def rigid_ok(T: torch.Tensor, tol: float = RIGID_TOL) -> torch.Tensor:
    """(...) bool: ``T`` (..., 4, 4) is a finite rigid transform (R^T R = I, det R = +1, last row
    [0, 0, 0, 1], each within ``tol``)."""
    T64 = T.double()
    finite = torch.isfinite(T64).flatten(-2).all(-1)
    T64 = torch.where(finite[..., None, None], T64, torch.eye(4, dtype=T64.dtype, device=T64.device) * 2)
    R = T64[..., :3, :3]
    eye = torch.eye(3, dtype=T64.dtype, device=T64.device)
    ortho = (R.transpose(-1, -2) @ R - eye).abs().flatten(-2).amax(-1) <= tol
    proper = (torch.linalg.det(R) - 1.0).abs() <= tol
    last = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=T64.dtype, device=T64.device)
    bottom = (T64[..., 3, :] - last).abs().amax(-1) <= tol
    return finite & ortho & proper & bottom


def intrinsics_ok(K: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """(...) bool: ``K`` (..., 3, 3) fits an image of ``size`` = (H, W) pixels: finite, positive focal
    lengths, no skew, last row [0, 0, 1], and the principal point within an eighth of the image
    size of the image centre ((W - 1) / 2, (H - 1) / 2).  A K made for another resolution (e.g.
    the full image while the map is at stride 2, or the reverse) puts the principal point a
    quarter of an image or more off and fails."""
    h, w = size
    K64 = K.double()
    finite = torch.isfinite(K64).flatten(-2).all(-1)
    K64 = torch.nan_to_num(K64, nan=0.0, posinf=0.0, neginf=0.0)
    focal = (K64[..., 0, 0] > 0) & (K64[..., 1, 1] > 0)
    skew = K64[..., 0, 1].abs() <= 1e-6 * K64[..., 0, 0].abs()
    last = torch.tensor([0.0, 0.0, 1.0], dtype=K64.dtype, device=K64.device)
    bottom = ((K64[..., 2, :] - last).abs().amax(-1) <= 1e-6) & (K64[..., 1, 0].abs() <= 1e-6)
    centre = ((K64[..., 0, 2] - (w - 1) / 2.0).abs() <= w / 8.0) & ((K64[..., 1, 2] - (h - 1) / 2.0).abs() <= h / 8.0)
    return finite & focal & skew & bottom & centre


def invert_rigid(T: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4): the inverse of a rigid ``T`` (..., 4, 4): [R^T | -R^T t]."""
    R, t = T[..., :3, :3], T[..., :3, 3:]
    Rt = R.transpose(-1, -2)
    out = torch.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3:] = -Rt @ t
    out[..., 3, 3] = 1.0
    return out


def relative_pose(world_from_dst: torch.Tensor, world_from_src: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4) float32 ``dst_from_src`` = (world_from_dst)^-1 world_from_src: maps sender (src)
    camera coordinates to receiver (dst) camera coordinates.  Composed in float64 so that world
    positions of hundreds of metres cancel exactly enough; both inputs (..., 4, 4) rigid."""
    return (invert_rigid(world_from_dst.double()) @ world_from_src.double()).float()


def pixel_transfer(K_src: torch.Tensor, K_dst: torch.Tensor,
                   dst_from_src: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The per-edge matrices of reprojection: ``A = K_dst R K_src^-1`` (E, 3, 3) and ``b = K_dst t``
    (E, 3), float32, composed in float64 ([R | t] = ``dst_from_src``; both K with last row
    [0, 0, 1]).  A sender pixel (u, v) of planar depth d lands at ``q = d A [u, v, 1]^T + b``:
    receiver pixel (q_0 / q_2, q_1 / q_2) at planar depth q_2 (the module docstring's
    backproject, transform, project, in one 3 x 3 product)."""
    T = dst_from_src.double()
    Kd = K_dst.double()
    A = Kd @ T[:, :3, :3] @ torch.linalg.inv(K_src.double())
    b = (Kd @ T[:, :3, 3:])[..., 0]
    return A.float(), b.float()


def reproject(depth: torch.Tensor, K_src: torch.Tensor, K_dst: torch.Tensor,
              dst_from_src: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Where each sender pixel lands in the receiver's image.

    depth        : (E, h, w) metres, the sender's planar depth on its (h, w) grid
    K_src        : (E, 3, 3) sender intrinsics of that grid (last row [0, 0, 1])
    K_dst        : (E, 3, 3) receiver intrinsics of its grid (last row [0, 0, 1])
    dst_from_src : (E, 4, 4) rigid, sender camera -> receiver camera (:func:`relative_pose`)
    returns uv (E, h, w, 2) receiver pixel coordinates (u = column, v = row; meaningless where
    z <= 0) and z (E, h, w) receiver-frame planar depth in metres, both differentiable in ``depth``
    """
    e, h, w = depth.shape
    A, b = pixel_transfer(K_src, K_dst, dst_from_src)
    u, v = pixel_centres(h, w, device=depth.device)
    d = depth.float()
    A = A[:, :, :, None, None]                                                   # (E, 3, 3, 1, 1)
    q = [d * (A[:, k, 0] * u + A[:, k, 1] * v + A[:, k, 2]) + b[:, k, None, None] for k in range(3)]
    z = q[2]
    zs = torch.where(z.abs() > 1e-12, z, torch.full_like(z, 1e-12))
    return torch.stack([q[0] / zs, q[1] / zs], dim=-1), z


def edge_ok(edge_index: torch.Tensor, pose_dst: torch.Tensor, pose_src: torch.Tensor, K: torch.Tensor,
            size: tuple[int, int]) -> torch.Tensor:
    """(E,) bool: edges whose message can be placed at all: not a self-loop, the receiver's pose
    (``pose_dst`` (M, 4, 4), indexed by the edge's target) and the sender's pose (``pose_src``
    (M, 4, 4), by its source) finite and rigid, and both drones' K (M, 3, 3) fitting an image of
    ``size``.  A receiver with a bad pose or K therefore takes nothing from anyone."""
    src, dst = edge_index
    pose_good_dst, pose_good_src = rigid_ok(pose_dst), rigid_ok(pose_src)
    k_good = intrinsics_ok(K, size)
    return (src != dst) & pose_good_dst[dst] & pose_good_src[src] & k_good[src] & k_good[dst]


def splat(values: torch.Tensor, uv: torch.Tensor, z: torch.Tensor, valid: torch.Tensor, receiver: torch.Tensor,
          n_receivers: int, size: tuple[int, int], *, sender: torch.Tensor | None = None,
          z_min: float = Z_MIN) -> Splat:
    """Forward-splat E edges' source pixels into their receivers' grids, nearest pixel, z-buffer.

    values      : (E, C, h, w) per source pixel, any float dtype (gradient flows to the winners);
                  or, with ``sender``, (S, C, h, w) per sending drone, edge e carrying ``values[sender[e]]``
    uv          : (E, h, w, 2) receiver pixel coordinates of each source pixel (u = column, v = row)
    z           : (E, h, w) receiver-frame planar depth, metres (the winners' z keep its gradient)
    valid       : (E, h, w) bool, source pixels that may be splatted (e.g. depth known, edge usable)
    receiver    : (E,) int64 in [0, n_receivers), the receiving drone of each edge
    n_receivers : M
    size        : (H, W) of the receiver grid
    sender      : None, or (E,) int64 rows of ``values``
    returns :class:`Splat` (M receivers; see there)
    """
    e, h, w = z.shape
    c = values.shape[1]
    H, W = size
    device = z.device
    zd = z.detach().float().reshape(-1)
    col = torch.floor(uv[..., 0].detach().float() + 0.5).reshape(-1)
    row = torch.floor(uv[..., 1].detach().float() + 0.5).reshape(-1)
    inside = (valid.reshape(-1) & torch.isfinite(zd) & (zd > z_min) & torch.isfinite(col) & torch.isfinite(row)
              & (col >= 0) & (col < W) & (row >= 0) & (row < H))
    src_idx = torch.nonzero(inside).squeeze(1)                                   # (P,) flat source pixel e*h*w + p
    edge_of = torch.div(src_idx, h * w, rounding_mode="floor")
    recv = receiver.to(device=device, dtype=torch.int64)[edge_of]
    lin = recv * (H * W) + row[src_idx].long() * W + col[src_idx].long()         # (P,) flat receiver pixel
    zin = zd[src_idx]
    n_pix = n_receivers * H * W
    zbuf = torch.full((n_pix,), float("inf"), device=device).scatter_reduce(0, lin, zin, "amin", include_self=True)
    win = zin == zbuf[lin]
    best = torch.full((n_pix,), -1, dtype=torch.int64, device=device).scatter_reduce(
        0, lin[win], src_idx[win], "amax", include_self=True)                    # (M*H*W,) winning source, -1
    hit = best >= 0
    hit_pix = torch.nonzero(hit).squeeze(1)
    winners = best[hit_pix]
    win_edge = torch.div(winners, h * w, rounding_mode="floor")
    rows = winners if sender is None else sender.to(device)[win_edge] * (h * w) + winners % (h * w)
    flat_values = values.permute(0, 2, 3, 1).reshape(-1, c)
    out = values.new_zeros((n_pix, c)).index_copy(0, hit_pix, flat_values[rows])
    zout = z.new_zeros(n_pix).index_copy(0, hit_pix, z.reshape(-1)[winners])
    source = torch.full((n_pix,), -1, dtype=torch.int64, device=device)
    source[hit_pix] = win_edge
    return Splat(out.reshape(n_receivers, H, W, c).permute(0, 3, 1, 2), zout.reshape(n_receivers, 1, H, W),
                 hit.reshape(n_receivers, 1, H, W), source.reshape(n_receivers, H, W))


def splat_edges(values: torch.Tensor, depth: torch.Tensor, valid: torch.Tensor, edge_index: torch.Tensor,
                pose_own: torch.Tensor, pose_sent: torch.Tensor, K: torch.Tensor) -> Splat:
    """Every drone's per-pixel ``values`` forward-splatted into each of its receivers' views.

    values     : (M, C, h, w) what each drone sends, per pixel of its (h, w) grid
    depth      : (M, h, w) metres, the planar depth the sender places them with
    valid      : (M, h, w) bool, pixels the sender sends (e.g. a known depth)
    edge_index : (2, E) int64, column (j, i) = j sends to i
    pose_own   : (M, 4, 4) world_from_camera each receiver uses for itself
    pose_sent  : (M, 4, 4) world_from_camera each sender sent
    K          : (M, 3, 3) intrinsics of the (h, w) grid (every drone's view has the same size)
    returns :class:`Splat` over the M receivers on the (h, w) grid (``z`` differentiable in
    ``depth``); ``source`` indexes the E columns of ``edge_index``.  Edges failing
    :func:`edge_ok` contribute nothing; so does every source pixel that lands outside, behind,
    or has no finite positive depth.
    """
    m, c, h, w = values.shape
    ok = edge_ok(edge_index, pose_own, pose_sent, K, (h, w))
    kept = torch.nonzero(ok).squeeze(1)
    src, dst = edge_index[0, kept], edge_index[1, kept]
    good = valid & torch.isfinite(depth) & (depth > 0)                          # (M, h, w)
    d = torch.where(good, depth, torch.ones_like(depth))        # placeholder, never splatted: keeps NaN out of grads
    T = relative_pose(pose_own[dst], pose_sent[src])
    uv, z = reproject(d[src], K[src], K[dst], T)
    out = splat(values, uv, z, good[src], dst, m, (h, w), sender=src)
    if kept.numel() == 0:
        return out
    source = torch.where(out.source >= 0, kept[out.source.clamp_min(0)], out.source)
    return Splat(out.values, out.z, out.hit, source)
