"""Ground truth derived from rendered views, poses and the scene (pure NumPy).

One module per truth; each computes arrays from what the renderer and the flight
already give (depth, poses, intrinsics), so it knows nothing of files or GL.
"""

from .visibility import COVIS_TOLERANCE, bits_dtype, covisibility

__all__ = ["COVIS_TOLERANCE", "bits_dtype", "covisibility"]
