"""Conditions in the renderers: RGB changes, geometry never; the atmosphere is
Koschmieder's law on each pixel's ray distance, recoverable from the stored data;
clear_noon is the sun key's light in clear air, and re-lighting a scene to it renders
the scene built under it."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from swarmgen.config import CameraConfig, SceneConfig, SunConfig
from swarmgen.flight import camera_rotation, intrinsics, pixel_rays, world_from_camera
from swarmgen.render.atmosphere import apply_atmosphere, ray_length_factor
from swarmgen.scene.lighting import relight

CAM = CameraConfig(width=64, height=48)
TABLE = SceneConfig().condition_table()
BACKENDS = ("mujoco", "pyrender")


@pytest.fixture(scope="module")
def poses(small_flight):
    """Four flight poses and a level view with sky in its upper half."""
    picks = [small_flight.world_from_camera[9 * k, (3 * k + 1) % small_flight.n_drones] for k in range(4)]
    return np.stack(picks + [world_from_camera([0.0, 0.0, 30.0], camera_rotation(0.0, -10.0, 0.0))])


@pytest.fixture(scope="module")
def rendered(gl_platform, small_scene, poses):
    """{(backend, condition name): [View per pose]}; also each condition with an
    atmosphere in clear air (``name + "/clear"``: the same light, visibility inf)."""
    from swarmgen.render import make_renderer

    out = {}
    specs = dict(TABLE)
    specs.update({f"{n}/clear": dataclasses.replace(c, visibility="inf") for n, c in TABLE.items() if c.beta > 0})
    for backend in BACKENDS:
        for name, spec in specs.items():
            with make_renderer(backend, relight(small_scene, spec), CAM) as r:
                out[backend, name] = [r.render(T) for T in poses]
    return out


@pytest.mark.parametrize("backend", BACKENDS)
def test_conditions_change_rgb_never_depth_classes_or_instances(rendered, backend):
    base = rendered[backend, "clear_noon"]
    for name in TABLE:
        for v, b in zip(rendered[backend, name], base):
            np.testing.assert_array_equal(v.depth, b.depth)
            np.testing.assert_array_equal(v.segmentation, b.segmentation)
            np.testing.assert_array_equal(v.instance, b.instance)
        if name != "clear_noon":
            diff = np.mean([np.abs(v.rgb.astype(int) - b.rgb).mean() for v, b in zip(rendered[backend, name], base)])
            assert diff > 3, (name, diff)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_atmosphere_is_koschmieder_on_the_ray_distance(rendered, poses, backend):
    """out = lit * t + 255 * airlight * (1 - t), t = exp(-beta * range) within the
    rounding step, where range comes from an independent ray computation
    (flight.pixel_rays: planar depth per metre of ray) and lit from the clear-air render."""
    K = intrinsics(CAM.width, CAM.height, CAM.fov)
    rows, cols = np.mgrid[0:CAM.height, 0:CAM.width]
    for name, c in TABLE.items():
        if c.beta == 0:
            continue
        for T, v, lit in zip(poses, rendered[backend, name], rendered[backend, f"{name}/clear"]):
            _, _, per_metre = pixel_rays(K, T, rows, cols)
            hit = v.depth > 0
            rng = np.where(hit, v.depth / per_metre, np.inf)
            t = np.exp(-c.beta * rng)[..., None]
            want = lit.rgb * t + 255.0 * np.asarray(c.airlight) * (1 - t)
            assert np.abs(v.rgb - want).max() <= 0.5 + 1e-3
            sky = ~hit
            if sky.any():  # sky pixels take the airlight
                assert (v.rgb[sky] == np.rint(255 * np.asarray(c.airlight))).all()


def test_pure_function_handles_clear_air_and_matches_the_formula():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    depth = rng.uniform(0, 300, (6, 8)).astype(np.float32)
    depth[0, :3] = 0
    K = intrinsics(8, 6, 70.0)
    assert apply_atmosphere(rgb, depth, K, 0.0, (1, 1, 1)) is rgb
    out = apply_atmosphere(rgb, depth, K, 0.01, (0.2, 0.5, 0.9))
    u, v = np.meshgrid(np.arange(8.0), np.arange(6.0))
    length = np.sqrt(((u - K[0, 2]) / K[0, 0]) ** 2 + ((v - K[1, 2]) / K[1, 1]) ** 2 + 1)
    np.testing.assert_allclose(ray_length_factor(K, 6, 8), length, rtol=1e-6)
    t = np.where(depth > 0, np.exp(-0.01 * depth * length), 0.0)[..., None]
    want = rgb * t + 255 * np.array([0.2, 0.5, 0.9]) * (1 - t)
    assert out.dtype == np.uint8 and np.abs(out - want).max() <= 0.5 + 1e-3
    assert (out[0, :3] == np.rint(255 * np.array([0.2, 0.5, 0.9]))).all()


SCENE_YAML = "neighborhood: {size: [160.0, 160.0]}\n"
TRAJ_YAML = "drones: 2\nframes: 2\npath: {amplitude: [30.0, 30.0]}\ncamera: {width: 48, height: 40}\n"


def _render(tmp_path, name, *flags):
    from swarmgen.cli.main import main

    (tmp_path / "s.yaml").write_text(SCENE_YAML)
    (tmp_path / "t.yaml").write_text(TRAJ_YAML)
    out = tmp_path / name
    assert main(["render", "--out", str(out), "--scene", str(tmp_path / "s.yaml"), "--trajectory",
                 str(tmp_path / "t.yaml"), "--no-progress", *flags]) == 0
    from swarmgen.store import load_manifest, read_shard

    m = load_manifest(out)
    return [read_shard(out / m.shards[i]["file"]) for i in sorted(m.shards)]


def test_the_relation_is_recovered_from_stored_data(gl_platform, tmp_path):
    """A user inverts the stored atmosphere with the stored depth, intrinsics and condition
    attributes alone: range = depth * |K^-1 [u, v, 1]|, and the stored foggy RGB is the
    stored clear-air RGB (same light, --visibility inf) faded by t to the airlight."""
    fog = _render(tmp_path, "fog", "--condition", "foggy")
    clear = _render(tmp_path, "clear", "--condition", "foggy", "--visibility", "inf")
    for f, c in zip(fog, clear):
        cond = json.loads(f.attrs["condition"])
        assert cond["name"] == "foggy" and cond["beta"] == pytest.approx(3.912 / cond["visibility"])
        assert json.loads(c.attrs["condition"])["beta"] == 0.0
        np.testing.assert_array_equal(f.depth, c.depth)
        np.testing.assert_array_equal(f.instance, c.instance)
        K = f.intrinsics
        h, w = f.depth.shape[-2:]
        v, u = np.mgrid[0:h, 0:w].astype(float)
        pix = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T
        rng = np.where(f.depth > 0, f.depth * np.linalg.norm(pix, axis=-1), np.inf)
        t = np.exp(-cond["beta"] * rng)[..., None]
        air = 255.0 * np.asarray(cond["airlight"])
        assert np.abs(f.rgb - (c.rgb * t + air * (1 - t))).max() <= 0.5 + 1e-3
        # ...and inverted: the clear-air colour back, within the rounding step amplified by 1/t
        near = (t[..., 0] > 0.2)
        lit = (f.rgb - air * (1 - t)) / t
        assert near.mean() > 0.3 and np.abs(lit - c.rgb)[near].max() <= 0.5 / 0.2 + 1e-3


def test_clear_noon_is_the_light_of_the_sun_key_in_clear_air():
    """A scene file without conditions (its ``sun:`` key at the SunConfig defaults) is lit
    by clear_noon: the same sun and ambient, white light, no atmosphere."""
    c, sun = SceneConfig().condition_spec(), SunConfig()
    assert c.name == "clear_noon"
    assert (c.sun_azimuth, c.sun_elevation, c.sun_intensity, c.ambient) == (
        sun.azimuth, sun.elevation, sun.intensity, sun.ambient)
    assert c.sun_color == c.ambient_color == (1.0, 1.0, 1.0) and c.sun_shadows
    assert c.visibility == "inf" and c.beta == 0.0


@pytest.mark.parametrize("backend,shadows", [("mujoco", "baked"), ("pyrender", "baked"), ("mujoco", "map")])
def test_clear_noon_relit_from_another_condition_renders_the_scene_built_under_it(
        gl_platform, small_scene, poses, rendered, backend, shadows):
    """Bit for bit on this machine (the job builds the geometry once and re-lights it per
    condition): a scene built under clear_noon and the same scene lit foggy, then lit
    clear_noon again, render the same four arrays; no atmosphere pass is left behind."""
    from swarmgen.render import make_renderer

    foggy = relight(small_scene, TABLE["foggy"])
    back = relight(foggy, TABLE["clear_noon"])
    assert back is not small_scene and back.condition == small_scene.condition
    if shadows == "baked":
        want = rendered[backend, "clear_noon"]
    else:
        with make_renderer(backend, small_scene, CAM, shadows) as r:
            want = [r.render(T) for T in poses]
    with make_renderer(backend, back, CAM, shadows) as r:
        got = [r.render(T) for T in poses]
    for g, w in zip(got, want):
        for k in ("rgb", "depth", "segmentation", "instance"):
            np.testing.assert_array_equal(getattr(g, k), getattr(w, k), err_msg=k)
