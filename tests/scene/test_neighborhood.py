"""The procedural neighbourhood: content per class, ids, determinism, textures, shadows."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import ConfigError, NeighborhoodConfig, SceneConfig, rng_for
from swarmgen.scene import build_scene
from swarmgen.scene.lighting import sun_direction

SMALL = SceneConfig(neighborhood=NeighborhoodConfig(size=(220.0, 220.0)))


@pytest.fixture(scope="module")
def scene():
    return build_scene(SMALL, rng_for(0, "scene"))


def names_of(scene, cls):
    cid = {c.name: c.id for c in scene.classes}[cls]
    return [p.name for p in scene.parts if p.class_id == cid]


def test_every_class_is_present_with_its_content(scene):
    assert any("house" in n for n in names_of(scene, "building"))
    veg = names_of(scene, "vegetation")
    assert any("tree" in n for n in veg) and any("lawn" in n for n in veg)
    assert any("road_" in n for n in names_of(scene, "road"))
    assert any("sidewalk" in n for n in names_of(scene, "road"))
    veh = names_of(scene, "vehicle")
    assert any("traffic" in n for n in veh) and any("car" in n or "parked" in n for n in veh)
    assert any("driveway" in n for n in names_of(scene, "background"))


def test_instance_ids_unique_and_classes_valid(scene):
    ids = [p.instance_id for p in scene.parts]
    assert sorted(ids) == list(range(1, len(ids) + 1))
    valid = {c.id for c in scene.classes}
    assert {p.class_id for p in scene.parts} <= valid
    table = scene.instance_table()
    for p in scene.parts:
        assert table[p.instance_id] == p.class_id


def test_meshes_are_well_formed(scene):
    for p in scene.parts:
        assert p.vertices.shape[1] == 3 and p.faces.max() < len(p.vertices)
        assert p.uv.shape == (len(p.vertices), 2)
        assert np.all((p.uv >= 0) & (p.uv <= 1)), p.name
        assert p.texture in scene.textures


def test_houses_have_pitched_roofs_and_vary(scene):
    houses = [p for p in scene.parts if p.name.endswith("_house")]
    assert len(houses) >= 6
    heights = np.array([p.vertices[:, 2].max() for p in houses])
    footprints = np.array([np.ptp(p.vertices[:, 0]) * np.ptp(p.vertices[:, 1]) for p in houses])
    assert np.std(heights) > 0.5 and np.std(footprints) > 5.0
    for p in houses:  # the highest vertices form a ridge, narrower than the footprint
        top = p.vertices[p.vertices[:, 2] > p.vertices[:, 2].max() - 1e-6]
        assert min(np.ptp(top[:, 0]), np.ptp(top[:, 1])) < 1e-6


def test_same_seed_same_scene_other_seed_other_scene(scene):
    again = build_scene(SMALL, rng_for(0, "scene"))
    assert len(again.parts) == len(scene.parts)
    for a, b in zip(scene.parts, again.parts):
        assert a.name == b.name
        np.testing.assert_array_equal(a.vertices, b.vertices)
    for k in scene.textures:
        np.testing.assert_array_equal(scene.textures[k], again.textures[k])
    other = build_scene(SMALL, rng_for(1, "scene"))
    assert [p.name for p in other.parts] != [p.name for p in scene.parts]


def test_ground_texture_matches_ground_geometry(scene):
    """Roads are painted asphalt (grey, dark) and lawns green where their geometry is."""
    tex = scene.textures["ground"].astype(float)
    H, W, _ = tex.shape

    def colour_at(part):
        uv = (part.uv.mean(axis=0) + part.uv[0]) / 2  # off the centre line (lane marks)
        r, c = int((1 - uv[1]) * H), int(uv[0] * W)
        return tex[min(r, H - 1), min(c, W - 1)]

    road = [colour_at(p) for p in scene.parts if p.name.startswith("road_")]
    lawn = [colour_at(p) for p in scene.parts if p.name.endswith("_lawn")]
    road, lawn = np.array(road), np.array(lawn)
    assert np.all(road.max(1) - road.min(1) < 30) and np.all(road.mean(1) < 110)
    assert np.all(lawn[:, 1] > lawn[:, 0] + 15) and np.all(lawn[:, 1] > lawn[:, 2] + 15)


def test_baked_shadows_fall_away_from_the_sun(scene):
    """The shadowed texture is darker than the albedo on the side of houses away from the sun."""
    alb = scene.textures["ground"].astype(float).sum(-1)
    sh = scene.shadowed_textures["ground"].astype(float).sum(-1)
    assert np.all(sh <= alb + 1e-9)
    dark = sh < 0.9 * alb
    assert 0.02 < dark.mean() < 0.6
    sun = sun_direction(SMALL.sun.azimuth, SMALL.sun.elevation)
    away = -sun[:2] / np.linalg.norm(sun[:2])
    res, half = SMALL.ground_texture_resolution, SMALL.neighborhood.size[0] / 2

    def dark_at(xy):
        r, c = int((half - xy[1]) / res), int((xy[0] + half) / res)
        return bool(dark[r, c])

    behind, front = [], []
    for p in (p for p in scene.parts if p.name.endswith("_house")):
        centre = p.vertices.mean(0)[:2]
        reach = np.linalg.norm(np.ptp(p.vertices[:, :2], axis=0)) / 2 + 1.5  # past the corners
        behind.append(dark_at(centre + away * reach))
        front.append(dark_at(centre - away * reach))
    assert np.mean(behind) > 0.8 and np.mean(front) < 0.4, (np.mean(behind), np.mean(front))


def test_bad_scene_config_is_rejected():
    with pytest.raises(ConfigError, match="unknown scene generator"):
        build_scene(SceneConfig(generator="city"), rng_for(0, "scene"))
    with pytest.raises(ConfigError, match="must be in"):
        NeighborhoodConfig(park_fraction=2.0)


@pytest.mark.parametrize("size", [(50.0, 50.0), (50.0, 400.0), (100.0, 100.0), (77.0, 93.0), (150.0, 64.0)])
def test_every_valid_size_builds(size):
    """Small and elongated maps (down to the 50 m minimum) build for several seeds."""
    for seed in range(4):
        scene = build_scene(SceneConfig(neighborhood=NeighborhoodConfig(size=size)), rng_for(seed, "scene"))
        assert scene.n_triangles > 0
        assert np.all(np.isfinite(np.concatenate([p.vertices for p in scene.parts])))
