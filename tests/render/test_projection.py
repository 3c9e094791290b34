"""A pose against a projection: known world points are seen where K and the pose say."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import CameraConfig
from swarmgen.flight.camera import intrinsics, project
from swarmgen.render import make_renderer


@pytest.mark.parametrize("backend", ["mujoco", "pyrender"])
def test_buildings_are_seen_where_they_project(gl_platform, small_scene, small_flight, backend):
    """Project a point inside each building; the rendered pixel there shows that
    building in front of the point, unless something nearer occludes it."""
    cam = CameraConfig(width=160, height=120, fov=90.0)
    K = intrinsics(cam.width, cam.height, cam.fov)
    buildings = [p for p in small_scene.parts if p.class_id == 1]
    # a point inside each building's body: its projection falls inside the building's
    # silhouette, so the pixel there sees the building's surface in front of the point
    ids = np.array([p.instance_id for p in buildings])
    pts = np.array([p.vertices.mean(0) for p in buildings])
    size = np.array([np.linalg.norm(np.ptp(p.vertices, axis=0)) for p in buildings])
    r = make_renderer(backend, small_scene, cam, "baked", "auto")
    try:
        seen = occluded = 0
        for f in range(0, small_flight.n_frames, 10):
            for d in (0, 5, 10, 15):
                T = small_flight.world_from_camera[f, d]
                view = r.render(T)
                uv, z = project(pts, T, K)
                col, row = np.round(uv).astype(int).T
                inside = (z > 1) & (col >= 2) & (col < 158) & (row >= 2) & (row < 118)
                for k in np.flatnonzero(inside):
                    rd, ri = view.depth[row[k], col[k]], view.instance[row[k], col[k]]
                    if ri == ids[k]:  # its own surface, between the point and the camera
                        assert z[k] - size[k] < rd < z[k], (rd, z[k])
                        seen += 1
                    else:  # something else in front of it (a tree, a nearer house)
                        assert 0 < rd < z[k], (rd, z[k], ri, ids[k])
                        occluded += 1
        assert seen >= 50 and seen > 3 * occluded, (seen, occluded)
    finally:
        r.close()
