"""Optical flow between two frames of each drone, from depth, poses and object motion.

For drone i's pixel (u, v) with planar depth d > 0 at time t, the surface point is
``X = T_t (d K^-1 [u, v, 1])`` (world, metres).  At the other frame's time t' it is
``X' = M X`` where ``M`` is the motion of the object hit between t and t' (identity for
the static world and parked vehicles; ``D(t') D(t)^-1`` for a moving vehicle, with
``D`` its pose relative to t = 0 from ``scene.traffic.deltas``).  Projected with the
other frame's pose ``T_t'`` it lands at ``(u', v') = K x / z``, ``x = T_t'^-1 X'``, and
the flow is ``(du, dv) = (u' - u, v' - v)`` pixels in image axes (u right, v down).

Flags (uint8 bits) of each pixel:

- :data:`SURFACE` (1): a real surface was hit (d > 0); elsewhere the flow is 0;
- :data:`IN_VIEW` (2): ``X'`` lies in front of the other camera (z > 0) and inside its
  image (``-0.5 <= u' < W - 0.5``, same for v);
- :data:`VISIBLE` (4): not occluded there: ``z`` lies within the other frame's depths at
  the 2 x 2 pixel centres around ``(u', v')`` (:func:`.visibility.unoccluded`, 1 %).

``7`` means the flow is fully valid.  Warping frame t' by the flow (sampling it at
``(u + du, v + dv)``) reproduces frame t on valid pixels (tests/render/test_flow.py).
"""

from __future__ import annotations

import numpy as np

from .visibility import COVIS_TOLERANCE, depth_brackets

SURFACE, IN_VIEW, VISIBLE = 1, 2, 4
VALID = SURFACE | IN_VIEW | VISIBLE


def instance_motion(scene, time_from: float, time_to: float) -> tuple[np.ndarray, np.ndarray]:
    """World motion of every instance between two times.

    Returns (index (max_instance + 1,) int64 into ``motion``, 0 = static;
    motion (M + 1, 4, 4) float64 with ``motion[0]`` the identity and ``motion[k]``
    ``D(t_to) D(t_from)^-1`` of the k-th moving vehicle).
    """
    n_inst = max(p.instance_id for p in scene.parts) + 1
    index = np.zeros(n_inst, np.int64)
    moving = np.asarray(scene.moving_parts, np.int64)
    motion = np.eye(4)[None].repeat(len(moving) + 1, 0)
    if len(moving):
        D = scene.traffic.deltas([time_from, time_to])          # (2, M, 4, 4)
        motion[1:] = D[1] @ np.linalg.inv(D[0])
        index[[scene.parts[i].instance_id for i in moving]] = np.arange(1, len(moving) + 1)
    return index, motion


def optical_flow(depth: np.ndarray, instance: np.ndarray, T_from: np.ndarray, T_to: np.ndarray,
                 K: np.ndarray, depth_to: np.ndarray | None, motion: tuple[np.ndarray, np.ndarray] | None = None,
                 tolerance: float = COVIS_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """Flow of N views from one frame to another.

    depth, instance : (N, H, W) float32 metres (0 = nothing hit) / uint16 at time t
    T_from, T_to    : (N, 4, 4) float64 world_from_camera at t and at the other time t'
    K               : (3, 3) float64 intrinsics
    depth_to        : (N, H, W) depth at t' (for occlusion), or None when there is no
                      other frame (the flight's first / last frame): the flow is then 0
                      and only :data:`SURFACE` is set
    motion          : :func:`instance_motion` from t to t' (None: a static scene)
    Returns (flow (N, H, W, 2) float32 pixels, flags (N, H, W) uint8).
    """
    depth = np.asarray(depth)
    N, H, W = depth.shape
    flow = np.zeros((N, H, W, 2), np.float32)
    flags = np.where(depth > 0, SURFACE, 0).astype(np.uint8)
    if depth_to is None:
        return flow, flags
    import cv2

    vv, uu = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1], np.ones((H, W))], -1).reshape(-1, 3)
    T_from = np.asarray(T_from, np.float64)
    T_to = np.asarray(T_to, np.float64)
    to_from_world = np.linalg.inv(T_to)
    lo, hi = depth_brackets(depth_to)
    with np.errstate(divide="ignore"):  # inverse-depth brackets, as in visibility.covisibility
        ibr = np.stack([1.0 / (hi * (1 + tolerance)), 1.0 / (lo * (1 - tolerance))], -1)
    ibr = ibr.astype(np.float32).reshape(N, H, W, 2)
    lower = np.array([-1.0, -1.0, 1e-30])
    upper = np.array([np.nextafter(W - 1.0, -np.inf), np.nextafter(H - 1.0, -np.inf), 1e6])
    cols = 1024  # OpenCV point arrays as rows of 1024 (maps must be under 32767 wide)
    for i in range(N):
        valid = np.flatnonzero(depth[i].ravel() > 0)
        P = valid.size
        if P == 0:
            continue
        rows = -(-P // cols)
        Xc = np.zeros((rows * cols, 3))
        Xc[:P] = rays[valid] * depth[i].ravel()[valid, None].astype(np.float64)   # camera i at t
        rel = to_from_world[i] @ T_from[i]                                   # camera at t' <- camera at t
        if motion is not None:  # moving vehicles: through the world, moved with their vehicle
            index, M = motion
            k = index[instance[i].ravel()[valid]]
            movers = np.flatnonzero(k)
            if movers.size:
                X = Xc[movers] @ T_from[i, :3, :3].T + T_from[i, :3, 3]
                Mk = M[k[movers]]
                X = np.einsum("pij,pj->pi", Mk[:, :3, :3], X) + Mk[:, :3, 3]
                # back into camera-i-at-t coordinates, so one transform below serves every point
                inv = np.linalg.inv(T_from[i])
                Xc[movers] = X @ inv[:3, :3].T + inv[:3, 3]
        # (u - 0.5, v - 0.5, 1/z) in the other frame, bounds, depth brackets (as covisibility)
        KP = K @ rel[:3]
        M4 = np.zeros((4, 4))
        M4[:2], M4[2, 3], M4[3] = KP[:2] - 0.5 * KP[2], 1.0, KP[2]
        out = cv2.perspectiveTransform(Xc.astype(np.float32).reshape(rows, cols, 3), M4)
        inside = cv2.inRange(out, lower, upper).reshape(-1)[:P] != 0
        b = cv2.remap(ibr[i], out[..., 0], out[..., 1], cv2.INTER_NEAREST,
                      borderMode=cv2.BORDER_REPLICATE).reshape(-1, 2)[:P]
        iz = out[..., 2].reshape(-1)[:P]
        seen = inside & (iz >= b[:, 0]) & (iz <= b[:, 1])
        # flow from the same float32 projection (u, v < 2^13: steps below 1e-3 px);
        # behind the other camera (1/z <= 0) it is left 0
        front = iz > 0
        uv = out.reshape(-1, 3)[:P, :2] + np.float32(0.5)
        fl = flow[i].reshape(-1, 2)
        fl[valid, 0] = np.where(front, uv[:, 0] - uu.ravel()[valid], 0.0)
        fl[valid, 1] = np.where(front, uv[:, 1] - vv.ravel()[valid], 0.0)
        fg = flags[i].reshape(-1)
        fg[valid] |= (inside * IN_VIEW | seen * VISIBLE).astype(np.uint8)
    return flow, flags
