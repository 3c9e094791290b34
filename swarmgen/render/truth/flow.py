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
  the 2 x 2 pixel centres around ``(u', v')`` (:func:`.visibility.project_and_test`, 1 %).

``7`` means the flow is fully valid.  Warping frame t' by the flow (sampling it at
``(u + du, v + dv)``) reproduces frame t on valid pixels (tests/render/test_flow.py).
"""

from __future__ import annotations

import numpy as np

from .visibility import COVIS_TOLERANCE, camera_rays, inverse_brackets, point_rows, project_and_test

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
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = camera_rays(K, H, W)
    T_from = np.asarray(T_from, np.float64)
    to_from_world = np.linalg.inv(np.asarray(T_to, np.float64))
    ibr = inverse_brackets(depth_to, tolerance)
    for i in range(N):
        valid = np.flatnonzero(depth[i].ravel() > 0)
        P = valid.size
        if P == 0:
            continue
        Xc = rays[valid] * depth[i].ravel()[valid, None].astype(np.float64)  # camera i at t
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
        rel = to_from_world[i] @ T_from[i]                                   # camera at t' <- camera at t
        out, inside, seen = project_and_test(point_rows(Xc), K @ rel[:3], ibr[i])
        out = out.reshape(-1, 3)[:P]
        inside, seen = inside.reshape(-1)[:P], seen.reshape(-1)[:P]
        iz = out[:, 2]
        # flow from the same float32 projection (u, v < 2^13: steps below 1e-3 px);
        # behind the other camera (1/z <= 0) it is left 0
        front = iz > 0
        uv = out[:, :2] + np.float32(0.5)
        fl = flow[i].reshape(-1, 2)
        fl[valid, 0] = np.where(front, uv[:, 0] - uu.ravel()[valid], 0.0)
        fl[valid, 1] = np.where(front, uv[:, 1] - vv.ravel()[valid], 0.0)
        fg = flags[i].reshape(-1)
        fg[valid] |= (inside * IN_VIEW | seen * VISIBLE).astype(np.uint8)
    return flow, flags
