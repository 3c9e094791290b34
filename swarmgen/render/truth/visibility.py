"""Which other drones see each pixel's surface point (co-visibility) and pairwise overlap.

For drone i's pixel (u, v) with planar depth d > 0 at frame t, the surface point is
``X = T_i (d K^-1 [u, v, 1])`` (world, metres; ``T_i`` = world_from_camera, OpenCV
axes).  Drone j != i sees X when, at the same time t (every drone sees the same world
state, moving vehicles included):

1. X lies in front of j: ``z_j = (T_j^-1 X)_z > 0``;
2. it projects inside j's image: ``(u_j, v_j) = K_j x_j / z_j`` with
   ``-0.5 <= u_j < W - 0.5`` and ``-0.5 <= v_j < H - 0.5``;
3. it is not occluded there: ``z_j`` lies within the depths j rendered at the 2 x 2
   pixel centres around ``(u_j, v_j)`` (those > 0), widened by ``tolerance``:
   ``min D (1 - tol) <= z_j <= max D (1 + tol)``.

On a smooth surface the depth at ``(u_j, v_j)`` lies between the depths of the pixel
centres around it whatever the slope or resolution, so only float and rasterisation
error is left for ``tolerance`` (default :data:`COVIS_TOLERANCE` = 1 %); an occluder in
front of X gives depths well below ``z_j`` at all four centres.  Within a pixel of an
occlusion edge the four centres straddle both surfaces and the point counts as seen.

Outputs per frame:

- ``bits`` (N, H, W): bit j set when drone j sees pixel (i, u, v); the smallest
  unsigned integer type with N bits (:func:`bits_dtype`: uint8 up to 8 drones,
  uint16, uint32, uint64 up to 64); for more than 64 drones only the overlap is kept.
- ``overlap`` (N, N) float32: ``overlap[i, j]`` = fraction of i's valid pixels that j
  sees (the mean of bit j over them); the diagonal is 1 (a drone sees its own
  pixels); a drone with no valid pixel has a row of 0 (and 1 on the diagonal).
"""

from __future__ import annotations

import numpy as np

COVIS_TOLERANCE = 0.01


def bits_dtype(n_drones: int):
    """Smallest unsigned integer dtype with ``n_drones`` bits, or None above 64."""
    for dt in (np.uint8, np.uint16, np.uint32, np.uint64):
        if n_drones <= np.iinfo(dt).bits:
            return np.dtype(dt)
    return None


def depth_brackets(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min / max valid depth over the 2 x 2 pixel centres whose top-left is (r, c).

    depth : (N, H, W) metres, 0 = nothing hit (the last row / column is clamped).
    Returns (lo, hi), each (N * H * W,) float32 flattened over (n, r, c); +inf / -inf
    where none of the four is valid, so no depth lies inside.
    """
    d = np.asarray(depth, np.float32)
    dn = np.concatenate([d, d[:, -1:]], 1)
    dn = np.concatenate([dn, dn[:, :, -1:]], 2)
    quad = np.stack([dn[:, :-1, :-1], dn[:, :-1, 1:], dn[:, 1:, :-1], dn[:, 1:, 1:]])
    lo = np.where(quad > 0, quad, np.inf).min(0).reshape(-1)
    hi = np.where(quad > 0, quad, -np.inf).max(0).reshape(-1)
    return lo, hi


def camera_rays(K: np.ndarray, H: int, W: int) -> np.ndarray:
    """(H * W, 3) float64 rays K^-1 [u, v, 1] of every pixel centre (z = 1), row-major:
    a pixel's camera-frame point is its ray times its planar depth."""
    vv, uu = np.mgrid[0:H, 0:W]
    return np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1], np.ones((H, W))], -1).reshape(-1, 3)


def inverse_brackets(depth: np.ndarray, tolerance: float = COVIS_TOLERANCE) -> np.ndarray:
    """(N, H, W, 2) float32 inverse-depth form of :func:`depth_brackets` widened by
    ``tolerance``: z in [lo (1 - tol), hi (1 + tol)] <=> 1/z in [ibr[..., 0], ibr[..., 1]]."""
    N, H, W = np.shape(depth)
    lo, hi = depth_brackets(depth)
    with np.errstate(divide="ignore"):
        ibr = np.stack([1.0 / (hi * (1 + tolerance)), 1.0 / (lo * (1 - tolerance))], -1)
    return ibr.astype(np.float32).reshape(N, H, W, 2)


POINT_COLS = 1024  # OpenCV point arrays as rows of 1024 (its maps must be under 32767 wide)


def point_rows(points: np.ndarray) -> np.ndarray:
    """(P, 3) camera-frame points as a zero-padded (rows, POINT_COLS, 3) float32 array
    (a padded point projects to 1/z = 0, which :func:`project_and_test` never sees)."""
    rows = -(-len(points) // POINT_COLS)
    out = np.zeros((rows * POINT_COLS, 3), np.float32)
    out[:len(points)] = points
    return out.reshape(rows, POINT_COLS, 3)


def project_and_test(points: np.ndarray, KP: np.ndarray, ibr: np.ndarray):
    """Project :func:`point_rows` ``points`` with the 3 x 4 ``KP`` (= K [R | t] of the
    other view from these points' frame) and test conditions 1-3 of the module doc.

    ibr : (H, W, 2) :func:`inverse_brackets` of the other view.
    Returns (out (rows, cols, 3) float32 = (u - 0.5, v - 0.5, 1/z), inside (rows, cols)
    bool (conditions 1-2), seen (rows, cols) bool (1-3)).  OpenCV does the per-point
    work: ``perspectiveTransform`` with a 4 x 4 matrix, ``inRange`` for the bounds, and
    a nearest ``remap`` at (u - 0.5, v - 0.5) fetching the brackets at (floor u, floor v)
    (it rounds half to even, which differs from floor only at exact pixel centres, where
    both candidate brackets hold that centre's depth).
    """
    import cv2

    H, W = ibr.shape[:2]
    M4 = np.zeros((4, 4))
    M4[:2], M4[2, 3], M4[3] = KP[:2] - 0.5 * KP[2], 1.0, KP[2]
    out = cv2.perspectiveTransform(points, M4)
    lower = np.array([-1.0, -1.0, 1e-30])
    upper = np.array([np.nextafter(W - 1.0, -np.inf), np.nextafter(H - 1.0, -np.inf), 1e6])
    inside = cv2.inRange(out, lower, upper) != 0
    b = cv2.remap(ibr, out[..., 0], out[..., 1], cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    iz = out[..., 2]
    return out, inside, inside & (iz >= b[..., 0]) & (iz <= b[..., 1])


def covisibility(depth: np.ndarray, world_from_camera: np.ndarray, K: np.ndarray,
                 tolerance: float = COVIS_TOLERANCE, with_bits: bool = True):
    """Co-visibility of one frame of the swarm.

    depth             : (N, H, W) float32 planar depth, metres, 0 = nothing hit
    world_from_camera : (N, 4, 4) float64
    K                 : (3, 3) float64 intrinsics (shared by the drones)
    Returns (bits (N, H, W) of :func:`bits_dtype` or None, overlap (N, N) float32).

    Per pair (i, j), :func:`project_and_test` tests i's points in j's view (OpenCV, in
    inverse depth; 2.8x faster than the NumPy gathers it replaced, same bits but for
    float rounding).
    """
    depth = np.asarray(depth)
    N, H, W = depth.shape
    T = np.asarray(world_from_camera, np.float64)
    K = np.asarray(K, np.float64)
    dt = bits_dtype(N) if with_bits else None
    bits = np.zeros((N, H, W), dt) if dt is not None else None
    overlap = np.eye(N, dtype=np.float32)
    cam_from_world = np.linalg.inv(T)
    rays = camera_rays(K, H, W)
    flat = depth.reshape(N, -1)
    ibr = inverse_brackets(depth, tolerance)
    for i in range(N):
        valid = np.flatnonzero(flat[i] > 0)
        if valid.size == 0:
            continue
        P = valid.size
        Xc = point_rows(rays[valid] * flat[i, valid, None])
        acc = np.zeros(Xc.shape[0] * Xc.shape[1], dt) if dt is not None else None
        for j in range(N):
            if j == i:
                continue
            _, _, seen = project_and_test(Xc, K @ (cam_from_world[j] @ T[i])[:3], ibr[j])
            s = seen.reshape(-1)
            overlap[i, j] = np.count_nonzero(s) / P
            if acc is not None:
                acc |= s.astype(dt) << dt.type(j)
        if acc is not None:
            bits[i].reshape(-1)[valid] = acc[:P]
    return bits, overlap
