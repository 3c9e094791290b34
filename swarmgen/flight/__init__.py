"""Flight planning: formation-centre path, rotating grid, jitter and camera poses.

Pure NumPy, vectorised over frames and drones.  Conventions (WORLD x east, y north,
z up; CAMERA OpenCV x right, y down, z forward; pixel centres at (u, v) = (col, row))
are stated in :mod:`swarmgen.flight.camera`.
"""

from .camera import (
    camera_rotation,
    intrinsics,
    pixel_rays,
    project,
    quaternion_wxyz,
    world_from_camera,
)
from .formation import formation_positions, grid_angle, grid_index, grid_offsets, grid_shape
from .jitter import smooth_bounded_noise
from .path import centre_path, centre_velocity, path_heading
from .plan import FlightPlan, plan_flight

__all__ = [
    "FlightPlan", "camera_rotation", "centre_path", "centre_velocity", "formation_positions",
    "grid_angle", "grid_index", "grid_offsets", "grid_shape", "intrinsics", "path_heading",
    "pixel_rays", "plan_flight", "project", "quaternion_wxyz", "smooth_bounded_noise",
    "world_from_camera",
]
