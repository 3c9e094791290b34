"""bench/render_accuracy.py's ray caster against hand-computed hits on a glTF scene."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parents[2] / "bench"))

from render_accuracy import GlbRayCaster  # noqa: E402


def _glb() -> bytes:
    """Ground quad z = 0 over [-100, 100]^2 (class 2) and a 10 m cube on it at the
    origin, x, y in [-5, 5], z in [0, 10] (class 1), as two glTF nodes."""
    import trimesh

    ground = trimesh.Trimesh([[-100, -100, 0], [100, -100, 0], [100, 100, 0], [-100, 100, 0]],
                             [[0, 1, 2], [0, 2, 3]], process=False)
    ground.metadata["class_id"] = 2
    box = trimesh.creation.box(extents=(10, 10, 10))
    box.apply_translation((0, 0, 5))
    box.metadata["class_id"] = 1
    scene = trimesh.Scene()
    scene.add_geometry(ground, node_name="road_ground", geom_name="road_ground")
    scene.add_geometry(box, node_name="building_atlas", geom_name="building_atlas")
    return scene.export(file_type="glb")


def test_hits_match_geometry():
    caster = GlbRayCaster(_glb(), cell=8.0, chunk=3)  # chunk < rays: several chunks
    o = np.array([[0, 0, 50], [30, 30, 50], [-20, 0, 5], [0, 0, 50], [3, -2, 50], [50, 0, 20]], float)
    d = np.array([[0, 0, -1], [0, 0, -1], [1, 0, 0], [0, 0, 1], [0, 0, -2], [-1, 0, -1]], float)
    dist, face = caster.cast(o, d)
    # down onto the cube's top (z = 10); down onto the ground; sideways into the cube's
    # -x face (x = -5); up into the sky; a non-unit direction (distance in ray units);
    # a 45 degree ray from (50, 0, 20) meets the ground at x = 30, before the cube
    want = [40.0, 50.0, 15.0, np.inf, 20.0, 20.0]
    np.testing.assert_allclose(dist, want, rtol=0, atol=1e-5)
    cls = np.where(face >= 0, caster.class_id[np.maximum(face, 0)], -1)
    assert cls.tolist() == [1, 2, 1, -1, 1, 2]
    assert caster.n_triangles == 2 + 12


def test_nearest_of_stacked_hits():
    """A ray through the cube from above hits the top face (z = 10) first, not the
    bottom (z = 0) or the ground under it."""
    caster = GlbRayCaster(_glb())
    dist, face = caster.cast(np.array([[1.0, 1.0, 30.0]]), np.array([[0.0, 0.0, -1.0]]))
    assert abs(dist[0] - 20.0) < 1e-6 and caster.class_id[face[0]] == 1
