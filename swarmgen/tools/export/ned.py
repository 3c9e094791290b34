"""From swarmgen's frames to AirSim's: world ENU-like -> NED, OpenCV camera -> FRD body.

swarmgen: WORLD x east, y north, z up; CAMERA (OpenCV) x right, y down, z forward;
``p_world = R @ p_cam + t`` (docs/format.md).

AirSim: WORLD NED (x north, y east, z down), same origin; a vehicle / camera BODY
frame FRD (x forward along the optical axis, y right, z down).  A recording row holds
the body's position in NED and the rotation ``q`` with ``p_ned = R(q) @ p_body + pos``.
An AirSim pinhole camera sees a body point (x, y, z) at ``u = cx + f * y / x``,
``v = cy + f * z / x`` (image right = body y, image down = body z).

    p_ned  = NED_FROM_WORLD @ p_world          NED_FROM_WORLD = [[0,1,0],[1,0,0],[0,0,-1]]
    p_body = FRD_FROM_CV @ p_cam               FRD_FROM_CV    = [[0,0,1],[1,0,0],[0,1,0]]
    R_ned_from_body = NED_FROM_WORLD @ R_world_from_cam @ FRD_FROM_CV.T
    pos_ned = NED_FROM_WORLD @ t

Both fixed matrices are proper rotations (det +1), so the result is a rotation and its
quaternion is well defined.  The exported pose is the CAMERA's (swarmgen has no
separate vehicle body): the camera sits at the vehicle origin with no mount rotation.
"""

from __future__ import annotations

import numpy as np

from ...flight import quaternion_wxyz

NED_FROM_WORLD = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FRD_FROM_CV = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def airsim_pose(world_from_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """AirSim position and orientation of swarmgen camera poses.

    world_from_camera : (..., 4, 4) float64
    Returns pos_ned (..., 3) metres and q_wxyz (..., 4) unit (w, x, y, z), w >= 0, with
    ``p_ned = R(q) @ p_frd + pos_ned``.
    """
    T = np.asarray(world_from_camera, np.float64)
    R = NED_FROM_WORLD @ T[..., :3, :3] @ FRD_FROM_CV.T
    return T[..., :3, 3] @ NED_FROM_WORLD.T, quaternion_wxyz(R)
