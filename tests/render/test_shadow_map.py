"""``shadows: map`` casts the sun's shadows over the whole map, where a ray cast says.

MuJoCo's directional shadow map is a square of half-size ``stat.extent *
map.shadowclip`` around the light's axis; the backend sizes it to the map
(``mujoco_backend.shadow_clip``; it used to cover 2 x 2 m at the origin).  Checked
against an independent shadow truth: for each pixel, the world point from the rendered
depth, and a ray from it towards the sun (tools.raycast.TriangleCaster on the scene's
triangles): blocked = in shadow.  The map-mode image darker than the shadowless one
(``shadows: off``, same scene and lighting otherwise) must be where the sun is blocked,
and the sunlit ground where it is blocked must be darker, away from shadow edges, by
the factor that leaves only the ambient term (shadows used to come out black: MuJoCo
masks a shadow-casting light's ambient too).
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import CameraConfig, NeighborhoodConfig, SceneConfig
from swarmgen.flight import camera_rotation, intrinsics, pixel_rays, world_from_camera
from swarmgen.tools.raycast import TriangleCaster

CAM = CameraConfig(width=128, height=96)


@pytest.fixture(scope="module")
def scene():
    from swarmgen.scene import build_scene

    return build_scene(SceneConfig(neighborhood=NeighborhoodConfig(size=(240.0, 240.0))), np.random.default_rng(4))


def _poses(scene):
    """Down-looking views spread over the map, away from the origin (where the old map was)."""
    (x0, y0, _), (x1, y1, _) = np.asarray(scene.bounds)
    out = []
    for fx, fy, yaw in [(0.25, 0.25, 30.0), (0.75, 0.3, 120.0), (0.3, 0.75, 210.0), (0.7, 0.7, 300.0)]:
        R = camera_rotation(yaw, -60.0, 0.0)
        out.append(world_from_camera(np.array([x0 + fx * (x1 - x0), y0 + fy * (y1 - y0), 45.0]), R))
    return out


def _sun_blocked(scene, points):
    """(P,) bool: a ray from each world point (nudged 5 cm towards the sun) hits a triangle."""
    counts = np.array([len(p.faces) for p in scene.parts])
    tri = np.concatenate([p.vertices[p.faces] for p in scene.parts]).astype(np.float64)
    lo = np.array([p.vertices.min(0) for p in scene.parts]) - 1e-3
    hi = np.array([p.vertices.max(0) for p in scene.parts]) + 1e-3
    caster = TriangleCaster(tri, np.cumsum(counts) - counts, counts, lo, hi, chunk=512)
    u = np.asarray(scene.sun_direction, float)
    u = u / np.linalg.norm(u)
    dist, face = caster.cast(points + 0.05 * u, np.tile(u, (len(points), 1)))
    return face >= 0


def test_the_shadow_map_covers_the_map_and_matches_a_ray_cast(gl_platform, scene):
    from swarmgen.render import make_renderer
    from swarmgen.render.mujoco_backend import shadow_clip

    assert scene.condition.sun_shadows
    (x0, y0, _), (x1, y1, _) = np.asarray(scene.bounds)
    assert shadow_clip(scene) >= 0.5 * np.hypot(x1 - x0, y1 - y0)
    K = intrinsics(CAM.width, CAM.height, CAM.fov)
    ground = {c.id for c in scene.classes if c.name in ("background", "road")}  # hit + background = bare ground
    assert ground
    with make_renderer("mujoco", scene, CAM, "map") as shaded, make_renderer("mujoco", scene, CAM, "off") as plain:
        precision, recall, factors, darkened = [], [], [], 0
        for T in _poses(scene):
            a, b = shaded.render(T), plain.render(T)
            assert np.array_equal(a.depth, b.depth) and np.array_equal(a.instance, b.instance)
            hit = a.depth > 0
            r, c = np.nonzero(hit)
            origin, direction, per_metre = pixel_rays(K, T, r, c)  # pixel centres at (c, r)
            pts = origin + direction * (a.depth[r, c] / per_metre)[:, None]
            blocked = np.zeros(hit.shape, bool)
            blocked[r, c] = _sun_blocked(scene, pts)
            la, lb = a.rgb.astype(float).sum(-1), b.rgb.astype(float).sum(-1)
            ratio = np.where(lb > 30, la / np.maximum(lb, 1), 1.0)
            dark = hit & (ratio < 0.8)
            # away from edges: the 3 x 3 neighbourhood agrees on blocked (texels, filtering)
            pad = np.pad(blocked, 1, mode="edge")
            same = np.all([pad[1 + dr:1 + dr + blocked.shape[0], 1 + dc:1 + dc + blocked.shape[1]] == blocked
                           for dr in (-1, 0, 1) for dc in (-1, 0, 1)], axis=0)
            interior = same & hit
            darkened += int(dark.sum())
            if (dark & interior).sum():
                precision.append((dark & interior & blocked).sum() / (dark & interior).sum())
            sunlit_ground = interior & blocked & np.isin(a.segmentation, list(ground)) & (lb > 90)
            if sunlit_ground.sum() > 20:
                recall.append((sunlit_ground & (ratio < 0.9)).sum() / sunlit_ground.sum())
                factors.append(np.median(ratio[sunlit_ground & (ratio < 0.9)]))
    assert darkened > 0.02 * len(_poses(scene)) * CAM.width * CAM.height, "hardly any shadow in map mode"
    assert precision and min(precision) >= 0.9, precision
    assert recall and min(recall) >= 0.85, recall
    # in shadow only the ambient term remains (as baked: scene.lighting), not black:
    # flat ground, n = +z, factor = ambient / (ambient + sun * cos(sun elevation))
    cond = scene.condition
    amb = cond.ambient * np.asarray(cond.ambient_color, float)
    direct = cond.sun_intensity * np.asarray(cond.sun_color, float) * max(scene.sun_direction[2], 0.0)
    expected = float(np.mean(amb / (amb + direct)))
    assert 0.2 < expected < 0.6
    assert np.allclose(factors, expected, atol=0.02), (factors, expected)
