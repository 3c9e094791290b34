"""swarmgen.tools.scene_preview: the pictures of a scene (``swarmgen scene preview``).

A small hilly neighbourhood (160 m map, 10 m relief, moving traffic) keeps it fast.
The written PNGs are read back and checked against independent computations: the
top-down map's class colours against a float64 ray cast (swarmgen.tools.raycast) of
every pixel from a straight-down camera whose axes the test writes out itself, the
oblique views' classes against the same ray cast from their poses, and the height
map's colours against the ground heights that vertical rays find.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import ConfigError, NeighborhoodConfig, SceneConfig, TerrainConfig, rng_for
from swarmgen.flight import intrinsics, pixel_rays
from swarmgen.tools.raycast import TriangleCaster, interior_mask

CFG = SceneConfig(neighborhood=NeighborhoodConfig(size=(160.0, 160.0)), traffic="moving",
                  terrain=TerrainConfig(relief=10.0, scale=60.0))
SIZE, VIEW = 128, (96, 72)


def _caster(scene):
    """Nearest hit on every scene triangle (vehicles at t = 0), one box per part."""
    mesh = scene.merged(0.0)
    counts = np.array([len(p.faces) for p in scene.parts])
    verts = scene.part_vertices(0.0)
    c = TriangleCaster(np.asarray(mesh.triangles, np.float64), np.cumsum(counts) - counts, counts,
                       np.array([v.min(0) for v in verts]) - 1e-3, np.array([v.max(0) for v in verts]) + 1e-3)
    return c, np.asarray(mesh.face_attributes["class_id"])


def _cast(caster, class_id, K, T, shape):
    """(class ids, planar depth, hit) of every pixel centre, each (H, W)."""
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]]
    o, d, per_metre = pixel_rays(K, T, rows.ravel(), cols.ravel())
    dist, face = caster.cast(o, d)
    hit = np.isfinite(dist)
    depth = np.where(hit, dist * per_metre, 0.0).reshape(shape)
    cls = np.where(hit, class_id[np.where(hit, face, 0)], 0).reshape(shape)
    return cls, depth, hit.reshape(shape)


@pytest.fixture(scope="module")
def made(gl_platform, tmp_path_factory):
    """(summary, the scene rebuilt from the same seed, the PNGs read back by name)."""
    from PIL import Image

    from swarmgen.scene import build_scene
    from swarmgen.tools.scene_preview import scene_preview

    out = tmp_path_factory.mktemp("scene_preview")
    summary = scene_preview(CFG, 3, out, size=SIZE, view_size=VIEW)
    scene = build_scene(CFG, rng_for(3, "scene"))
    images = {k: np.asarray(Image.open(p).convert("RGB")) for k, p in summary.paths.items()}
    return summary, scene, images


@pytest.fixture(scope="module")
def caster(made):
    return _caster(made[1])


def test_every_image_is_written_with_its_size(made):
    summary, scene, images = made
    assert set(images) == {"map", "map-classes", "oblique", "oblique-classes", "height"}
    assert all(p.name.startswith("neighborhood-s3-") for p in summary.paths.values())
    assert images["map"].shape == (SIZE, SIZE, 3) and images["height"].shape == (SIZE, SIZE, 3)
    assert images["map-classes"].shape[1:] == (SIZE, 3) and images["map-classes"].shape[0] > SIZE  # + legend
    assert images["oblique"].shape == (2 * VIEW[1], 2 * VIEW[0], 3)
    assert images["oblique-classes"].shape[1] == 2 * VIEW[0] and images["oblique-classes"].shape[0] > 2 * VIEW[1]
    assert (summary.parts, summary.triangles) == (len(scene.parts), scene.n_triangles)
    assert summary.build_s > 0 and summary.ground_range[1] - summary.ground_range[0] > 5.0
    # the RGB map is a rendered view, not the class colours
    assert len(np.unique(images["map"].reshape(-1, 3), axis=0)) > 500


def test_top_down_classes_agree_with_a_straight_down_ray_cast(made, caster):
    from swarmgen.tools.palette import class_lut
    from swarmgen.tools.scene_preview import MAP_FOV, map_pose

    summary, scene, images = made
    cam, T = map_pose(scene, SIZE)
    # the pose is straight down, north up: camera x = east, y = south, z = down, over the centre
    np.testing.assert_allclose(T[:3, :3], [[1, 0, 0], [0, -1, 0], [0, 0, -1]], atol=1e-12)
    lo, hi = scene.bounds
    np.testing.assert_allclose(T[:2, 3], 0.5 * (lo[:2] + hi[:2]))
    K = intrinsics(SIZE, SIZE, MAP_FOV)
    # the whole map is in the picture: every corner of the bounds projects inside it
    for x in (lo[0], hi[0]):
        for y in (lo[1], hi[1]):
            for z in (lo[2], hi[2]):
                p = K @ (T[:3, :3].T @ (np.array([x, y, z]) - T[:3, 3]))
                assert -0.5 <= p[0] / p[2] <= SIZE - 0.5 and -0.5 <= p[1] / p[2] <= SIZE - 0.5
    cls, depth, hit = _cast(*caster, K, T, (SIZE, SIZE))
    inner = interior_mask(depth, hit)
    assert inner.mean() > 0.5 and len(np.unique(cls[inner])) >= 4  # not a vacuous comparison
    png = images["map-classes"][:SIZE]
    expected = class_lut(scene.class_table())[cls]
    agree = np.all(png == expected, axis=-1)
    assert agree[inner].mean() >= 0.99, agree[inner].mean()
    assert agree.mean() >= 0.95


def test_oblique_views_agree_with_the_ray_cast_and_fly_above_the_ground(made, caster):
    from swarmgen.scene.terrain import scene_ground
    from swarmgen.tools.palette import class_lut
    from swarmgen.tools.scene_preview import OBLIQUE_ALTITUDE, OBLIQUE_FOV, OBLIQUE_PITCH, oblique_poses

    summary, scene, images = made
    labels, poses = oblique_poses(scene)
    assert labels == ["from south", "from east", "from north", "from west"]
    ground = scene_ground(scene)
    centre = 0.5 * (scene.bounds[0, :2] + scene.bounds[1, :2])
    for T in poses:
        assert T[2, 3] >= float(ground.height(T[:2, 3])) + OBLIQUE_ALTITUDE - 1e-9
        axis = T[:3, 2]  # optical axis: pitched down, pointing at the centre in plan
        assert np.degrees(np.arcsin(axis[2])) == pytest.approx(OBLIQUE_PITCH)
        towards = (centre - T[:2, 3]) / np.linalg.norm(centre - T[:2, 3])
        assert axis[:2] / np.linalg.norm(axis[:2]) @ towards == pytest.approx(1.0)
    K = intrinsics(*VIEW, OBLIQUE_FOV)
    lut = class_lut(scene.class_table())
    w, h = VIEW
    grid = images["oblique-classes"][:2 * h]
    tiles = [grid[:h, :w], grid[:h, w:], grid[h:, :w], grid[h:, w:]]
    for T, tile in zip(poses, tiles):
        cls, depth, hit = _cast(*caster, K, T, (h, w))
        inner = interior_mask(depth, hit)
        inner[:20, :90] = False  # the label in the top-left corner
        agree = np.all(tile == lut[cls], axis=-1)[inner]
        assert inner.sum() > 0.4 * h * w and agree.mean() >= 0.98, agree.mean()


def test_height_map_shows_the_ground_that_vertical_rays_find(made, caster):
    import cv2

    summary, scene, images = made
    from swarmgen.scene.terrain import scene_ground

    x0, y0, x1, y1 = scene_ground(scene).bounds
    lo, hi = summary.ground_range
    img = images["height"]
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_VIRIDIS)[:, 0, ::-1].astype(int)
    rng = np.random.default_rng(0)
    r, c = rng.integers(0, SIZE, 400), rng.integers(0, SIZE, 400)
    px = img[r, c].astype(int)
    level = np.argmin(((px[:, None, :] - lut[None]) ** 2).sum(-1), axis=1)
    on_lut = ((px - lut[level]) ** 2).sum(-1) == 0  # not a white contour pixel
    assert on_lut.mean() > 0.7 and (~on_lut).any()
    height = lo + level / 255.0 * (hi - lo)
    # independent: the first hit of a vertical ray at the pixel's map point, where it is open ground
    x = x0 + c / (SIZE - 1) * (x1 - x0)
    y = y1 - r / (SIZE - 1) * (y1 - y0)  # row 0 = north
    origins = np.stack([x, y, np.full_like(x, 500.0)], 1)
    dist, face = caster[0].cast(origins, np.tile([0.0, 0.0, -1.0], (len(x), 1)))
    cls = caster[1][face]
    names = {cl.name: cl.id for cl in scene.classes}
    open_ground = np.isfinite(dist) & np.isin(cls, [names["background"], names["road"]]) & on_lut
    assert open_ground.sum() > 100
    z = 500.0 - dist[open_ground]
    # colour steps of (hi - lo) / 255, the roads 3 cm and kerbs ~15 cm above the ground, the tiles 15 cm below
    np.testing.assert_array_less(np.abs(height[open_ground] - z), 0.3 + (hi - lo) / 255)


def test_bad_generator_and_relief_are_one_line_config_errors():
    from swarmgen.scene import build_scene
    from swarmgen.tools.scene_preview import generator_names, preview_config

    names = generator_names()
    assert {"neighborhood", "downtown", "rural"} <= set(names)
    with pytest.raises(ConfigError) as e:  # the registry's own list, as build_scene gives it
        build_scene(SceneConfig(generator="moon"), np.random.default_rng(0))
    assert str(e.value).split("valid: ")[1].split(", ") == names
    with pytest.raises(ConfigError, match=r"unknown scene generator 'moon'; valid: " + ", ".join(names)):
        preview_config(SceneConfig(), "moon")
    with pytest.raises(ConfigError, match=r"--relief 500: terrain.relief: must be in \[0, 200\]"):
        preview_config(SceneConfig(), None, 500.0)
    cfg = preview_config(SceneConfig(), "rural", None)
    assert cfg.generator == "rural" and cfg.rural == SceneConfig().rural
    assert preview_config(SceneConfig(), None, 12.0).terrain.relief == 12.0


def test_default_names():
    from swarmgen.tools.scene_preview import default_name

    assert default_name(SceneConfig(), 2, "scenes/hilly.yaml") == "neighborhood-hilly-s2"
    assert default_name(SceneConfig(generator="rural"), 0, "scenes/rural.yaml") == "rural-s0"
    assert default_name(SceneConfig(generator="rural"), 0, None, 24.0) == "rural-relief24-s0"
