"""Pinhole camera geometry: intrinsics, attitude, poses, projection and rays.

Conventions
-----------
WORLD : right-handed, x east, y north, z up, metres, ground at z = 0.
CAMERA : OpenCV axes, x right, y down, z forward along the optical axis, metres.
``world_from_camera`` (4, 4) maps homogeneous CAMERA coordinates to WORLD:
``p_world = R @ p_cam + position``; the columns of R are the camera axes in WORLD.

PIXELS : pixel (row r, col c) has its centre at continuous image coordinates
(u, v) = (c, r) (OpenCV); u grows to the right, v grows downwards, and the image
covers u in [-0.5, width - 0.5], v in [-0.5, height - 0.5].
``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]`` with f = (width / 2) / tan(fov / 2)
(fov horizontal), cx = (width - 1) / 2, cy = (height - 1) / 2.

ATTITUDE (degrees), applied as R = Rz(yaw) @ Ry(-pitch) @ Rx(roll) @ C in a body
frame whose x axis is the optical axis (C maps cam x -> -y_body, cam y -> -z_body,
cam z -> +x_body, so at zero attitude the camera looks east, level, image right =
south, image down = world down):

* yaw : heading of the optical axis, counter-clockwise from +x (east) seen from
  above; yaw = 90 looks north.
* pitch : elevation of the optical axis above the horizon; negative looks down,
  -90 straight down.
* roll : rotation about the optical axis, positive = CLOCKWISE as seen from behind
  the camera (right-hand rule about the forward axis): the camera's right side
  (+x_cam) dips below the horizon, like an aircraft's right wing down.  The scene
  then appears rotated COUNTER-CLOCKWISE in the image: a level point to the right
  of the image centre moves up (to smaller v).
"""

from __future__ import annotations

import numpy as np

# Camera axes expressed in the body frame (columns: cam x, cam y, cam z).
C_BODY_FROM_CAM = np.array([[0.0, 0.0, 1.0],
                            [-1.0, 0.0, 0.0],
                            [0.0, -1.0, 0.0]])


def intrinsics(width: int, height: int, fov_deg: float) -> np.ndarray:
    """Pinhole intrinsics K, (3, 3) float64, pixels; ``fov_deg`` is the horizontal FOV."""
    f = (width / 2.0) / np.tan(np.deg2rad(fov_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0],
                     [0.0, f, (height - 1) / 2.0],
                     [0.0, 0.0, 1.0]])


def axis_rotation(angle: np.ndarray, axis: int) -> np.ndarray:
    """Right-handed rotation by ``angle`` (radians, any shape) about body axis 0/1/2."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.zeros(angle.shape + (3, 3))
    R[..., axis, axis] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def camera_rotation(yaw, pitch, roll) -> np.ndarray:
    """World-from-camera rotation for attitudes (see the module docstring).

    Parameters
    ----------
    yaw, pitch, roll : (...) float64, degrees, broadcast together

    Returns
    -------
    rotations : (..., 3, 3) float64, maps CAMERA directions to WORLD
    """
    yaw, pitch, roll = np.broadcast_arrays(*(np.deg2rad(np.asarray(a, dtype=np.float64))
                                             for a in (yaw, pitch, roll)))
    return (axis_rotation(yaw, 2) @ axis_rotation(-pitch, 1) @ axis_rotation(roll, 0)) @ C_BODY_FROM_CAM


def world_from_camera(positions, rotations) -> np.ndarray:
    """Homogeneous pose from camera centre and rotation.

    Parameters
    ----------
    positions : (..., 3) float64, metres, world
    rotations : (..., 3, 3) float64, world_from_camera rotation

    Returns
    -------
    world_from_camera : (..., 4, 4) float64
    """
    positions, rotations = np.asarray(positions, np.float64), np.asarray(rotations, np.float64)
    batch = np.broadcast_shapes(positions.shape[:-1], rotations.shape[:-2])
    T = np.zeros(batch + (4, 4))
    T[..., :3, :3] = rotations
    T[..., :3, 3] = positions
    T[..., 3, 3] = 1.0
    return T


def quaternion_wxyz(rotations) -> np.ndarray:
    """Unit quaternions (w, x, y, z) with w >= 0 of rotation matrices.

    Parameters
    ----------
    rotations : (..., 3, 3) float64, proper rotations

    Returns
    -------
    quaternions : (..., 4) float64, same rotation as the matrix (scalar first)
    """
    from scipy.spatial.transform import Rotation

    rotations = np.asarray(rotations, np.float64)
    xyzw = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).as_quat()
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=-1)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(rotations.shape[:-2] + (4,))


def project(points_world, world_from_camera, K):
    """Project world points into the image.

    Parameters
    ----------
    points_world : (..., 3) float64, metres, world
    world_from_camera : (..., 4, 4) float64, broadcast against the points' batch
    K : (3, 3) float64

    Returns
    -------
    uv : (..., 2) float64, continuous pixel coordinates (u = col, v = row);
         meaningless where depth <= 0
    depth : (...) float64, metres, planar depth (z in the CAMERA frame);
         <= 0 for points behind the camera
    """
    T = np.asarray(world_from_camera, np.float64)
    R, t = T[..., :3, :3], T[..., :3, 3]
    d = np.asarray(points_world, np.float64) - t
    p = np.einsum("...ji,...j->...i", R, d)                      # R^T (p - t), camera frame
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * p[..., 0] / z + K[0, 1] * p[..., 1] / z + K[0, 2]
        v = K[1, 1] * p[..., 1] / z + K[1, 2]
    return np.stack([u, v], axis=-1), z


def pixel_rays(K, world_from_camera, rows, cols):
    """World rays through pixel centres (row r, col c) -> (u, v) = (c, r).

    Parameters
    ----------
    K : (3, 3) float64
    world_from_camera : (..., 4, 4) float64; its batch broadcasts against rows/cols
        (e.g. one camera (4, 4) with rows, cols (H, W); or (F, 1, 1, 4, 4) with (H, W))
    rows, cols : (P...) int or float, pixel indices (fractional allowed)

    Returns
    -------
    origins : (..., 3) float64, metres, world (the camera centre)
    directions : (..., 3) float64, unit vectors, world
    depth_per_distance : (...) float64, planar depth per metre along the ray
        (= z-component of the unit direction in the CAMERA frame, in (0, 1]); the
        planar depth of a hit at ray distance s is ``s * depth_per_distance``.
    """
    T = np.asarray(world_from_camera, np.float64)
    u, v = np.broadcast_arrays(np.asarray(cols, np.float64), np.asarray(rows, np.float64))
    y = (v - K[1, 2]) / K[1, 1]
    x = (u - K[0, 2] - K[0, 1] * y) / K[0, 0]
    d = np.stack([x, y, np.ones_like(x)], axis=-1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    directions = np.einsum("...ij,...j->...i", T[..., :3, :3], d)
    origins = np.broadcast_to(T[..., :3, 3], directions.shape).copy()
    return origins, directions, np.broadcast_to(d[..., 2], directions.shape[:-1]).copy()
