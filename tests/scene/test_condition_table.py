"""The condition table in the scene spec, and the shadows baked under a condition's sun."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from swarmgen.config import (
    DEFAULT_CONDITIONS,
    ConditionSpec,
    ConfigError,
    NeighborhoodConfig,
    SceneConfig,
    SunConfig,
    from_dict,
    rng_for,
    to_json,
)
from swarmgen.scene import build_scene
from swarmgen.scene.lighting import relight, sun_direction

SMALL = SceneConfig(neighborhood=NeighborhoodConfig(size=(160.0, 160.0)))
REQUIRED = ("clear_noon", "clear_morning", "clear_sunset", "overcast", "hazy", "foggy")


@pytest.fixture(scope="module")
def noon():
    return build_scene(SMALL, rng_for(0, "scene"))


def test_the_built_in_table_has_the_required_conditions_and_clear_noon_is_the_old_sun():
    table = SceneConfig().condition_table()
    assert all(n in table for n in REQUIRED)
    c = SceneConfig().condition_spec()
    old = SunConfig()  # the pre-conditions light
    assert c.name == "clear_noon"
    assert (c.sun_azimuth, c.sun_elevation, c.sun_intensity, c.ambient) == (
        old.azimuth, old.elevation, old.intensity, old.ambient)
    assert c.sun_color == c.ambient_color == (1.0, 1.0, 1.0)
    assert (c.sky_top, c.sky_bottom) == ((0.55, 0.7, 0.9), (0.85, 0.9, 0.95))  # MuJoCo's gradient of old
    assert c.visibility == "inf" and c.beta == 0.0
    assert table["overcast"].sun_shadows is False


def test_beta_is_koschmieder():
    for c in DEFAULT_CONDITIONS:
        if c.visibility != "inf":
            # t(visibility) = 2 %: the contrast threshold that defines meteorological visibility
            assert math.exp(-c.beta * c.visibility) == pytest.approx(0.02, rel=1e-3)
    assert ConditionSpec("x", visibility=float("inf")).visibility == "inf"  # stays JSON
    json.dumps(ConditionSpec("x", visibility=float("inf")).attrs(), allow_nan=False)


def test_yaml_keys_overrides_and_the_old_sun_key():
    cfg = from_dict(SceneConfig, {"condition": "hazy", "visibility": 900, "sun_elevation": 12, "sun_azimuth": 400})
    c = cfg.condition_spec()
    assert (c.visibility, c.sun_elevation, c.sun_azimuth) == (900.0, 12.0, 40.0)
    assert c.sun_color == SceneConfig().condition_table()["hazy"].sun_color
    # the old `sun:` key sets clear_noon's sun (and only clear_noon's)
    old = from_dict(SceneConfig, {"sun": {"azimuth": 200, "elevation": 30, "intensity": 1.0, "ambient": 0.2}})
    c = old.condition_spec()
    assert (c.sun_azimuth, c.sun_elevation, c.sun_intensity, c.ambient) == (200.0, 30.0, 1.0, 0.2)
    assert old.condition_table()["foggy"] == SceneConfig().condition_table()["foggy"]
    # entries add to or replace the built-in table by name
    extra = from_dict(SceneConfig, {"condition": "dusk", "conditions": [
        {"name": "dusk", "sun_elevation": 3, "visibility": "inf"}, {"name": "foggy", "visibility": 100}]})
    t = extra.condition_table()
    assert list(t)[:6] == list(REQUIRED) and t["dusk"].sun_elevation == 3.0 and t["foggy"].visibility == 100.0
    assert to_json(extra)  # JSON-ready


@pytest.mark.parametrize("data,message", [
    ({"condition": "night"}, "condition: unknown 'night'; valid: clear_noon, clear_morning, clear_sunset, overcast, "
                             "hazy, foggy"),
    ({"visibility": 0}, "visibility: must be metres > 0 or inf"),
    ({"visibility": "far"}, "visibility: must be metres > 0 or inf"),
    ({"sun_elevation": 0}, "sun_elevation: must be in (0, 90]"),
    ({"conditions": [{"name": "a", "sun_color": [1, 2, 0]}]}, "conditions.a.sun_color: RGB values must be in [0, 1]"),
    ({"conditions": [{"name": "a"}, {"name": "a"}]}, "'a' is given twice"),
    ({"conditions": [{"name": "bad name"}]}, "must be a word"),
    ({"conditions": [{"name": "b", "visibility": -5}]}, "conditions.b.visibility: must be metres > 0 or inf"),
    ({"sun": {"elevation": 20}, "conditions": [{"name": "clear_noon"}]}, "set its sun in one place"),
])
def test_bad_conditions_are_one_line_errors(data, message):
    with pytest.raises(ConfigError) as e:
        from_dict(SceneConfig, data, "scene.yaml")
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_relight_equals_building_under_the_condition(noon):
    for name in ("clear_sunset", "overcast"):
        cfg = dataclasses.replace(SMALL, condition=name)
        built = build_scene(cfg, rng_for(0, "scene"))
        lit = relight(noon, cfg.condition_spec())
        assert lit.condition == built.condition == cfg.condition_spec()
        np.testing.assert_array_equal(lit.sun_direction, built.sun_direction)
        for k in built.textures:
            np.testing.assert_array_equal(lit.texture(k), built.texture(k))
            np.testing.assert_array_equal(lit.textures[k], noon.textures[k])  # albedo never changes
        assert [p.instance_id for p in lit.parts] == [p.instance_id for p in built.parts]
    assert relight(noon, noon.condition) is noon


def _shadow(scene) -> np.ndarray:
    """(H, W) bool: ground texels darkened by the bake (shadow), from the textures only."""
    albedo = scene.textures["ground"].astype(int)
    shaded = scene.texture("ground", "baked").astype(int)
    return (albedo - shaded).sum(-1) > 6


def test_shadows_follow_the_sun_and_overcast_has_none(noon):
    table = SMALL.condition_table()
    sunset = relight(noon, table["clear_sunset"])
    overcast = relight(noon, table["overcast"])
    np.testing.assert_array_equal(overcast.texture("ground", "baked"), overcast.textures["ground"])
    assert _shadow(sunset).mean() > 2 * _shadow(noon).mean() > 0  # a 7 degree sun casts long shadows
    # shadows lie on the side away from the sun: the shadowed centroid of all ground texels,
    # relative to noon's, moves opposite to the sun's horizontal direction (image rows grow south)
    d = sun_direction(table["clear_sunset"].sun_azimuth, table["clear_sunset"].sun_elevation)[:2]
    rows, cols = np.nonzero(_shadow(sunset) & ~_shadow(noon))
    r0, c0 = np.nonzero(_shadow(noon))
    shift = np.array([cols.mean() - c0.mean(), -(rows.mean() - r0.mean())])  # (east, north) texels
    assert shift @ d < 0


def test_coloured_light_bakes_per_channel(noon):
    """In shadow only ambient light is left: shaded / albedo = ambient_c / (ambient_c + direct_c)."""
    c = SMALL.condition_table()["clear_sunset"]
    lit = relight(noon, c)
    albedo = noon.textures["ground"].astype(float)
    shaded = lit.texture("ground").astype(float)
    sun = sun_direction(c.sun_azimuth, c.sun_elevation)
    direct = c.sun_intensity * np.array(c.sun_color) * sun[2]
    ambient = c.ambient * np.array(c.ambient_color)
    full = _shadow(lit) & (albedo.min(-1) > 60)
    ratio = np.median(shaded[full] / albedo[full], axis=0)
    np.testing.assert_allclose(ratio, ambient / (ambient + direct), atol=0.03)
