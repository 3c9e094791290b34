"""Building variety in the neighbourhood (roof styles, garages, porches, varied
materials; docs/terrain.md).

Independent checks: roof shapes from their own vertices (heights, slopes and face
normals of the hull), ids per face against the fine table, uniqueness of houses from
what a camera above sees (roof style, roof swatch pixels, footprint), the atlas
swatches compared pixel-wise, and the default scene's digest.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from swarmgen.config import ConfigError, NeighborhoodConfig, SceneConfig
from swarmgen.config.dataset import rng_for
from swarmgen.config.scene import FINE_CLASSES, ROOF_STYLES, fine_class_id
from swarmgen.scene import build_scene, shapes
from swarmgen.scene.textures import SWATCH, VARIED
from tests.scene.test_downtown import check_gltf
from tests.scene.test_fine_classes import DIGESTS, scene_digest

VARIETY = NeighborhoodConfig(size=(300.0, 300.0), roof_styles=ROOF_STYLES, garage_probability=0.5,
                             porch_probability=0.5, varied_materials=True)


@pytest.fixture(scope="module")
def varied():
    return build_scene(SceneConfig(neighborhood=VARIETY), rng_for(1, "scene"))


def test_defaults_keep_the_paper_scene():
    nb = NeighborhoodConfig()
    assert nb.default_variety and nb.roof_styles == ("gable", "hip")
    explicit = NeighborhoodConfig(roof_styles=["gable", "hip"], garage_probability=0.0, porch_probability=0.0,
                                  varied_materials=False)
    assert explicit.default_variety
    s = build_scene(SceneConfig(neighborhood=explicit), rng_for(0, "scene"))
    assert scene_digest(s) == DIGESTS["default"]


def test_config_errors():
    with pytest.raises(ConfigError, match="roof_styles.*dome"):
        NeighborhoodConfig(roof_styles=("gable", "dome"))
    with pytest.raises(ConfigError, match="roof_styles"):
        NeighborhoodConfig(roof_styles=())
    with pytest.raises(ConfigError, match="garage_probability"):
        NeighborhoodConfig(garage_probability=1.5)


@pytest.mark.parametrize("roof", ROOF_STYLES)
def test_roof_shapes(roof):
    L, W, wall, rh = 10.0, 8.0, 4.0, 2.0
    walls, top = shapes.house(L, W, wall, rh, roof, 0, 0)
    assert walls[1] == "wall" and top[1] in ("roof", "flatroof")
    m = top[0]
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    z = m.vertices[:, 2]
    up = m.face_normals[:, 2] > 0.05  # the faces a camera above sees
    tilt = np.degrees(np.arccos(m.face_normals[up, 2]))
    area = m.area_faces[up]
    if roof == "flat":
        assert top[1] == "flatroof" and np.isclose(z.max(), wall + 0.35) and tilt.max() < 1e-6
    elif roof == "shed":  # one slope, rising towards +y, no ridge
        assert np.isclose(z.max(), wall + 0.6 * rh)
        n = m.face_normals[up & (m.face_normals[:, 2] < 0.999)]
        assert len(n) and np.all(n[:, 1] < -0.05) and np.allclose(n[:, 0], 0, atol=1e-9)
    elif roof == "mansard":  # steep lower slopes on four sides, a shallow top
        assert np.isclose(z.max(), wall + rh)
        steep = (tilt > 45) & (tilt < 89)
        shallow = tilt < 45
        assert area[steep].sum() > 0.3 * area.sum() and area[shallow].sum() > 0.05 * area.sum()
        n = m.face_normals[up][steep]
        assert (n[:, 0] > 0.1).any() and (n[:, 0] < -0.1).any() and (n[:, 1] > 0.1).any() and (n[:, 1] < -0.1).any()
    else:  # gable and hip: two (four) pitched sides up to the ridge
        assert np.isclose(z.max(), wall + rh)
        ends = np.abs(m.face_normals[up, 0]) > 0.1
        assert ends.any() == (roof == "hip")


def test_garage_and_porch_shapes():
    p = shapes.porch(4.0, 2.0, 2.6, 1.0, -3.0, -1, 0, 0)
    kinds = [k for _, k, _ in p]
    assert kinds == ["plinth", "post", "post", "roof"]
    v = np.concatenate([m.vertices for m, _, _ in p])
    assert v[:, 1].max() <= -3.0 + 1e-9 and v[:, 1].min() >= -3.0 - 2.2 - 1e-9  # outside the wall, on the -y side
    assert np.isclose(v[:, 0].min(), 1.0 - 2.2) and np.isclose(v[:, 2].max(), 2.6 + 0.45)
    g = shapes.garage(3.4, 6.0, 2.6, 0)
    assert [k for _, k, _ in g] == ["wall", "flatroof"]


def test_ids_and_fine_classes(varied):
    parts = varied.parts
    assert len({p.instance_id for p in parts}) == len(parts)
    lut = varied.fine_to_coarse()
    building = SceneConfig().class_id("building")
    for p in parts:
        assert np.all(lut[p.fine] == p.class_id), p.name
    garages = [p for p in parts if p.name.endswith("_garage")]
    houses = [p for p in parts if p.name.endswith("_house")]
    assert len(garages) > 5 and len(houses) > 30
    allowed = {fine_class_id(n) for n in ("wall", "roof", "flat_roof")}
    for p in garages + houses:
        assert p.class_id == building and set(np.unique(p.fine)) <= allowed, p.name
    # roofs: the faces facing up over a house's top are roof or flat_roof, its vertical faces wall
    for p in houses:
        n = np.cross(*(p.vertices[p.faces][:, 1:] - p.vertices[p.faces][:, :1]).transpose(1, 0, 2))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        vertical = np.abs(n[:, 2]) < 1e-6
        top = p.vertices[p.faces][:, :, 2].min(1) > p.vertices[:, 2].max() - 0.2  # the roof's top faces
        assert np.all(p.fine[top] != fine_class_id("wall")), p.name
        assert np.any(p.fine[vertical] == fine_class_id("wall")), p.name
    assert {c.name for c in FINE_CLASSES} >= {"wall", "roof", "flat_roof"}


def test_every_style_and_porches_appear(varied):
    houses = [p for p in varied.parts if p.name.endswith("_house")]
    styles = {_style(p) for p in houses}
    assert styles == set(ROOF_STYLES), styles
    porches = sum(_posts(p) for p in houses)
    assert 0.25 * len(houses) < porches < 0.75 * len(houses)


def _style(p) -> str:
    """A house's roof style read off its geometry (the faces above the walls' top)."""
    tri = p.vertices[p.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(n, axis=1) / 2
    n /= 2 * area[:, None]
    roofish = p.fine != fine_class_id("wall")
    wall_top = tri[~roofish][:, :, 2].max()
    big = roofish & (tri[:, :, 2].min(1) > wall_top - 0.2) & (n[:, 2] > 0.05)
    if not big.any():
        return "?"
    tilt = np.degrees(np.arccos(np.clip(n[big, 2], -1, 1)))
    a = area[big]
    if (p.fine[big] == fine_class_id("flat_roof")).all() and tilt.max() < 1:
        return "flat"
    if ((tilt > 45) & (tilt < 89)).any() and a[tilt > 45].sum() > 0.3 * a.sum():
        return "mansard"
    # directions of the sloped faces in the house's plan (heading unknown): distinct up to sign
    d = n[big][tilt > 1][:, :2]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    ang = np.round(np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 360)
    dirs = np.unique(ang)
    if len(dirs) == 1:
        return "shed"
    return "hip" if len(dirs) >= 4 else "gable"


def _posts(p) -> bool:
    """Whether the house has thin (18 cm) vertical posts: its porch."""
    tri = p.vertices[p.faces]
    # faces of width 0.18 m in plan that are vertical
    w = np.ptp(tri[:, :, :2], axis=1)
    h = np.ptp(tri[:, :, 2], axis=1)
    return bool(np.any((np.isclose(np.hypot(w[:, 0], w[:, 1]), 0.18, atol=1e-6)) & (h > 2.0)))


def test_no_two_houses_look_alike_from_above(varied):
    atlas = varied.textures["atlas"]
    sig = []
    for p in (q for q in varied.parts if q.name.endswith("_house")):
        roof = p.fine != fine_class_id("wall")
        uv = p.uv[p.faces[roof]].reshape(-1, 2)
        cols = (uv[:, 0] * atlas.shape[1]).astype(int) // SWATCH
        rows = ((1 - uv[:, 1]) * atlas.shape[0]).astype(int) // SWATCH
        swatch = (int(np.median(rows)), int(np.median(cols)))
        plan = np.sort(np.ptp(p.vertices[:, :2], axis=0)).round(1)
        sig.append((_style(p), swatch, tuple(plan)))
    assert len(set(sig)) == len(sig)
    # the roofs' looks alone (style and swatch) repeat rarely
    assert len({s[:2] for s in sig}) > 0.8 * len(sig)


def test_varied_swatches_differ(varied):
    atlas = varied.textures["atlas"].astype(np.float64)
    rows, cols = atlas.shape[0] // SWATCH, atlas.shape[1] // SWATCH
    tiles = atlas.reshape(rows, SWATCH, cols, SWATCH, 3).transpose(0, 2, 1, 3, 4)
    tiles = tiles.reshape(-1, SWATCH, SWATCH, 3)
    used = tiles[tiles.reshape(len(tiles), -1).max(1) > 0]
    assert len(used) > sum(n for _, n in VARIED.values()) * 0.5
    flat = used.reshape(len(used), -1)
    d = np.abs(flat[:, None, ::7] - flat[None, :, ::7]).mean(-1)
    np.fill_diagonal(d, np.inf)
    assert d.min() > 2.0  # grey levels: no two swatches the same picture


def test_deterministic_and_same_layout(varied):
    again = build_scene(SceneConfig(neighborhood=VARIETY), rng_for(1, "scene"))
    assert scene_digest(again) == scene_digest(varied)
    plain = build_scene(SceneConfig(neighborhood=replace(VARIETY, roof_styles=("gable", "hip"), garage_probability=0,
                                                         porch_probability=0, varied_materials=False)),
                        rng_for(1, "scene"))
    a = [p.name for p in varied.parts if not p.name.endswith("_garage")]
    assert a == [p.name for p in plain.parts]
    for p, q in zip((p for p in varied.parts if not p.name.endswith("_garage")), plain.parts):
        if p.name.startswith("road_") or p.name.endswith("_lawn"):
            np.testing.assert_array_equal(p.vertices, q.vertices)


def test_gltf_export(varied):
    check_gltf(varied)
