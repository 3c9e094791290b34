"""Terrain under the neighbourhood (scene/terrain.py, docs/terrain.md).

Truths are independent of the code under test: the field's range and edge fade from
a dense sampling, the surfaces from float64 vertical ray casts (tools/raycast.py) of
the built scene, rendered depth / ids / normals against a ray cast of every pixel
(tests/render/test_backends.RayCaster), baked shadows against rays cast towards the
sun, the export through trimesh's glTF loader.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from swarmgen.config import CameraConfig, ConfigError, NeighborhoodConfig, PathConfig, SceneConfig, TrajectoryConfig
from swarmgen.config.dataset import rng_for
from swarmgen.config.scene import TerrainConfig
from swarmgen.flight import camera_rotation, intrinsics, pixel_rays, plan_flight, world_from_camera
from swarmgen.scene import build_scene
from swarmgen.scene.terrain import make_terrain, scene_terrain
from swarmgen.tools.raycast import TriangleCaster, interior_mask
from tests.render.test_backends import RayCaster
from tests.scene.test_downtown import check_gltf
from tests.scene.test_fine_classes import DIGESTS, scene_digest

HILLY = TerrainConfig(relief=24.0, scale=70.0)
SMALL = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0), cars_per_road_km=60.0),
                    terrain=HILLY, traffic="moving")


@pytest.fixture(scope="module")
def hilly():
    return build_scene(SMALL, rng_for(3, "scene"))


def _terrain(cfg=SMALL, seed=3):
    W, H = cfg.neighborhood.size
    return scene_terrain(cfg.terrain, (-W / 2, -H / 2, W / 2, H / 2), rng_for(seed, "scene"))


def _caster(parts):
    """A TriangleCaster over ``parts`` (one box per part) and the part of every face."""
    tri = np.concatenate([p.vertices[p.faces] for p in parts])
    counts = np.array([len(p.faces) for p in parts])
    c = TriangleCaster(tri, np.cumsum(counts) - counts, counts, np.array([p.vertices.min(0) for p in parts]) - 1e-3,
                       np.array([p.vertices.max(0) for p in parts]) + 1e-3)
    return c, np.repeat(np.arange(len(parts)), counts)


def _down(caster, xy, z=500.0):
    """World z of the first surface under each (x, y) (R, 2) seen from above, and its face."""
    o = np.column_stack([xy, np.full(len(xy), z)])
    d = np.tile([0.0, 0.0, -1.0], (len(xy), 1))
    dist, face = caster.cast(o, d)
    return z - dist, face


# ----------------------------------------------------------------------------- defaults

def test_flat_by_default_and_default_scene_unchanged():
    assert SceneConfig().terrain == TerrainConfig() and TerrainConfig().relief == 0
    s = build_scene(SceneConfig(terrain=TerrainConfig(relief=0.0, scale=55.0)), rng_for(0, "scene"))
    assert scene_digest(s) == DIGESTS["default"]


def test_config_errors():
    with pytest.raises(ConfigError, match="terrain.relief"):
        TerrainConfig(relief=-1)
    with pytest.raises(ConfigError, match="terrain.scale"):
        TerrainConfig(relief=5, scale=1)
    with pytest.raises(ConfigError, match="uptown.*flat"):
        SceneConfig(generator="uptown", terrain=TerrainConfig(relief=10))
    with pytest.raises(ConfigError, match="altitude_reference"):
        PathConfig(altitude_reference="ground")


# ----------------------------------------------------------------------------- the field

def test_field_range_fade_and_smoothness():
    t = make_terrain(30.0, 80.0, (-150, -100, 150, 100), np.random.default_rng(7))
    g = np.stack(np.meshgrid(np.linspace(-150, 150, 301), np.linspace(-100, 100, 201)), -1)
    h = t.height(g)
    assert h.shape == (201, 301)
    assert 27.0 <= h.max() - h.min() <= 33.0  # normalised on a 64 x 64 grid
    edge = np.concatenate([h[0], h[-1], h[:, 0], h[:, -1]])
    assert np.abs(edge).max() < 1e-9  # meets the flat fields beyond the map
    slope = np.abs(np.diff(h, axis=1)).max()  # per metre
    assert 0.05 < slope < 1.0
    curv = np.abs(np.diff(h, 2, axis=1)).max()  # smooth: second difference per m^2
    assert curv < 0.2  # ~relief / (scale / 2)^2; rough noise of the same range would give ~relief
    # the 1 m bilinear sampling the shadow bake uses: millimetres off
    xy = np.random.default_rng(0).uniform((-150, -100), (150, 100), (5000, 2))
    assert np.abs(t.sampled(1.0).height(xy) - t.height(xy)).max() < 0.02  # curvature / 8 per m^2


def test_deterministic_per_seed_and_the_layout_of_the_flat_scene(hilly):
    again = build_scene(SMALL, rng_for(3, "scene"))
    assert scene_digest(again) == scene_digest(hilly)
    other = build_scene(SMALL, rng_for(4, "scene"))
    assert scene_digest(other) != scene_digest(hilly)
    flat = build_scene(replace(SMALL, terrain=TerrainConfig()), rng_for(3, "scene"))
    # same parts but the ground (one quad flat, tiles on terrain), same plan view
    names = [p.name for p in hilly.parts if not p.name.startswith("ground")]
    assert names == [p.name for p in flat.parts if p.name != "ground"]
    hp = {p.name: p for p in hilly.parts}
    for p in flat.parts:
        if p.name.startswith(("road_", "block_")) and p.name.endswith(("_house", "_sidewalk")) or \
                p.name.startswith("road_"):
            q = hp[p.name]
            np.testing.assert_allclose(q.vertices[:, :2].min(0), p.vertices[:, :2].min(0), atol=1e-6)
            np.testing.assert_allclose(q.vertices[:, :2].max(0), p.vertices[:, :2].max(0), atol=1e-6)


def test_ground_in_tiles_of_a_few_hundred_triangles(hilly):
    tiles = [p for p in hilly.parts if p.name.startswith("ground")]
    assert len(tiles) > 20
    assert max(len(p.faces) for p in tiles) <= 200
    assert np.ptp(np.concatenate([p.vertices[:, 2] for p in tiles])) > 0.8 * HILLY.relief


# ----------------------------------------------------------------------------- surfaces

def test_roads_follow_the_terrain(hilly):
    t = _terrain()
    roads = [p for p in hilly.parts if p.name.startswith("road_")]
    v = np.concatenate([p.vertices for p in roads])
    assert np.abs(v[:, 2] - (t.height(v[:, :2]) + 0.03)).max() < 1e-9  # vertices on the field
    # between vertices too: a vertical ray anywhere on a road hits the road, at the
    # field height + 3 cm within 1 cm (no ground pokes through, no step at joints)
    caster, part = _caster(hilly.parts)
    rng = np.random.default_rng(0)
    xy = []
    for p in roads:
        lo, hi = p.vertices[:, :2].min(0), p.vertices[:, :2].max(0)
        xy.append(rng.uniform(lo + 0.05, hi - 0.05, (40, 2)))
    xy = np.concatenate(xy)
    z, face = _down(caster, xy)
    cls = np.array([hilly.parts[i].class_id for i in part[face]])
    name = [hilly.parts[i].name for i in part[face]]
    onroad = np.array([n.startswith("road_") for n in name])
    # street trees and vehicles overhang some points; the rest must be road
    assert onroad.mean() > 0.8 and np.all(cls[onroad] == SMALL.class_id("road"))
    # the road interpolates the field linearly between vertices <= 4 m apart: off by
    # up to curvature * cell^2 / 8 (a few cm on these steep 24 m / 70 m hills), and
    # always within the 15 cm the bare ground lies below the field
    err = z[onroad] - (t.height(xy[onroad]) + 0.03)
    assert np.median(np.abs(err)) < 0.02 and np.abs(err).max() < 0.12, np.abs(err).max()
    # hills, not a plane: the roads climb and fall
    assert np.ptp(t.height(xy)) > 5.0


def test_lots_sit_on_the_sidewalk_slab_and_buildings_on_pads(hilly):
    t = _terrain()
    for p in hilly.parts:
        if p.name.endswith("_lawn") or p.name.endswith("_driveway"):
            d = p.vertices[:, 2] - t.height(p.vertices[:, :2])
            assert np.all((d > 0.15) & (d < 0.2)), p.name  # kerb + 2 or 4 cm
        if p.class_id == SMALL.class_id("building"):
            base = p.vertices[p.vertices[:, 2] < p.vertices[:, 2].min() + 1e-6]  # the foundation's bottom
            lo, hi = base[:, :2].min(0), base[:, :2].max(0)
            g = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 7), np.linspace(lo[1], hi[1], 7)), -1)
            # the foundation reaches below the ground everywhere under the footprint box
            assert p.vertices[:, 2].min() < t.height(g.reshape(-1, 2)).min() - 0.25, p.name
    assert sum(p.name.endswith("_house") for p in hilly.parts) > 10


def test_baked_shadows_line_up_with_rays_to_the_sun(hilly):
    from swarmgen.scene.lighting import ground_shadow_mask

    bake = hilly.bake
    sun = hilly.sun_direction
    mask = ground_shadow_mask(bake.casters, sun, bake.ground, terrain=bake.terrain)
    caster = _split_caster(bake.casters)
    rng = np.random.default_rng(1)
    g = bake.ground
    rows = rng.integers(0, g.shape[0], 3000)
    cols = rng.integers(0, g.shape[1], 3000)
    x = g.x0 + (cols + 0.5) * g.res
    y = g.y0 + g.height - (rows + 0.5) * g.res
    xy = np.column_stack([x, y])
    o = np.column_stack([xy, bake.terrain.height(xy) + 0.1])
    dist, _ = caster.cast(o, np.tile(sun, (len(o), 1)))
    lit = ~np.isfinite(dist)
    m = mask[rows, cols]
    sure = (m > 0.9) | (m < 0.1)  # away from the penumbra
    agree = np.mean((m[sure] > 0.5) == ~lit[sure])
    assert (~lit).mean() > 0.05  # plenty of shadow on the sample
    assert agree > 0.97, agree


def _split_caster(tri, size=40.0):
    """TriangleCaster over triangles grouped into size x size m cells (by centroid)."""
    c = tri.mean(1)[:, :2]
    key = np.floor(c / size).astype(int)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    order = np.argsort(inv.ravel(), kind="stable")
    tri, inv = tri[order], inv.ravel()[order]
    counts = np.bincount(inv)
    first = np.cumsum(counts) - counts
    lo = np.array([tri[f:f + n].reshape(-1, 3).min(0) for f, n in zip(first, counts)]) - 1e-3
    hi = np.array([tri[f:f + n].reshape(-1, 3).max(0) for f, n in zip(first, counts)]) + 1e-3
    return TriangleCaster(tri, first, counts, lo, hi)


def test_moving_vehicles_stay_on_the_road(hilly):
    tr = hilly.traffic
    assert tr is not None and tr.moving.sum() >= 5
    t = _terrain()
    road = SMALL.class_id("road")
    fixed = [p for p in hilly.parts if p.texture == "ground"]  # the surfaces (no tree crowns overhead)
    caster, part = _caster(fixed)
    climbs = []
    for time_s in (0.0, 6.0, 12.0):
        verts = hilly.part_vertices(time_s)
        st = tr.states([time_s])
        for v in np.nonzero(tr.moving)[0]:
            pv = verts[tr.part_index[v]]
            c = st["position"][0, v, :2]
            z, face = _down(caster, c[None])
            assert fixed[part[face[0]]].class_id == road, fixed[part[face[0]]].name  # over a road from above
            reach = tr.size[v, 0] / 2 + abs(tr.centre_local[v, 0])  # box end from the reference point
            grade = np.abs(t.gradient(c[None])[0]).max()
            bottom = pv[:, 2].min() - (tr.centre_local[v, 2] - tr.size[v, 2] / 2)  # the frame's ground level
            # on the road surface within the level frame's tilt error (grade * reach) and 2 cm
            assert abs(bottom - z[0]) < grade * reach + 0.02, (time_s, v, bottom, z[0])
            # the vehicle table's box centre rides along
            assert abs(st["position"][0, v, 2] - (pv[:, 2].min() + pv[:, 2].max()) / 2) < 0.05
            climbs.append(z[0])
    assert np.ptp(climbs) > 3.0  # they do drive over hills


def test_scene_ground(hilly):
    from swarmgen.scene.terrain import FLAT, scene_ground

    xy = np.random.default_rng(0).uniform(-90, 90, (50, 2))
    np.testing.assert_array_equal(scene_ground(hilly).height(xy), _terrain().height(xy))
    flat = build_scene(replace(SMALL, terrain=TerrainConfig(), neighborhood=NeighborhoodConfig(size=(100.0, 100.0))),
                       rng_for(0, "scene"))
    assert scene_ground(flat) is FLAT


def test_gltf_export_loads_back(hilly):
    check_gltf(hilly)


def test_build_time_at_the_default_map():
    cfg = SceneConfig(terrain=TerrainConfig(relief=30.0), traffic="moving")
    t0 = time.process_time()  # CPU seconds: the machine is shared
    s = build_scene(cfg, rng_for(0, "scene"))
    cpu = time.process_time() - t0
    assert cpu <= 10.0, cpu
    assert np.ptp(s.bounds[:, 2]) > 30.0


# ----------------------------------------------------------------------------- flight

def test_flight_altitude_above_datum_or_terrain():
    t = _terrain()
    base = TrajectoryConfig(drones=4, frames=20, path=PathConfig(amplitude=(60.0, 60.0)))
    datum = plan_flight(base, np.random.default_rng(1))
    same = plan_flight(base, np.random.default_rng(1), ground=t)  # datum: the ground is ignored
    np.testing.assert_array_equal(same.positions, datum.positions)
    follow = replace(base, path=replace(base.path, altitude_reference="terrain"))
    above = plan_flight(follow, np.random.default_rng(1), ground=t)
    np.testing.assert_array_equal(above.positions[..., :2], datum.positions[..., :2])
    np.testing.assert_allclose(above.positions[..., 2] - t.height(above.positions[..., :2]),
                               datum.positions[..., 2], atol=1e-9)
    assert np.ptp(above.positions[..., 2] - datum.positions[..., 2]) > 3.0
    from swarmgen.config import SwarmgenError
    from swarmgen.scene.terrain import FLAT

    with pytest.raises(SwarmgenError, match="altitude_reference"):
        plan_flight(follow, np.random.default_rng(1))
    np.testing.assert_array_equal(plan_flight(follow, np.random.default_rng(1), ground=FLAT).positions,
                                  datum.positions)
    np.testing.assert_allclose(above.world_from_camera[..., :3, 3], above.positions)


# ----------------------------------------------------------------------------- rendering

CAM = CameraConfig(width=96, height=80)


def _poses():
    """Oblique views over the hills and one looking along a slope from low."""
    out = []
    for k, (x, y, yaw, pitch) in enumerate([(-40, -50, 30, -50), (30, -20, 120, -60), (0, 40, 250, -45),
                                            (-60, 20, -20, -70), (50, 50, 200, -35), (0, -80, 90, -20)]):
        z = 55.0 if k < 5 else 18.0
        out.append(world_from_camera([x, y, z], camera_rotation(float(yaw), float(pitch), 0.0)))
    return np.stack(out)


def test_depth_and_ids_on_slopes_match_a_ray_cast(gl_platform, hilly):
    from swarmgen.render import make_renderer

    r = make_renderer("mujoco", hilly, CAM)
    try:
        views = [r.render(T) for T in _poses()]
    finally:
        r.close()
    caster = RayCaster(hilly)
    K = intrinsics(CAM.width, CAM.height, CAM.fov)
    rows, cols = np.mgrid[0:CAM.height, 0:CAM.width]
    ok_d = ok_i = n_i = n_d = 0
    for T, v in zip(_poses(), views):
        o, d, per_metre = pixel_rays(K, T, rows.ravel(), cols.ravel())
        dist, face = caster.cast(o, d)
        depth = np.where(np.isfinite(dist), dist * per_metre, 0.0).reshape(rows.shape)
        hit = (depth > 0) & (depth < CAM.far * 0.999)
        inner = interior_mask(np.where(hit, depth, 0.0), hit)
        err = np.abs(v.depth.astype(np.float64)[inner] - depth[inner])
        ok_d += int((err <= 0.01 + 1e-3 * depth[inner]).sum())
        n_d += int(inner.sum())
        f = np.where(hit.ravel(), face, 0)
        inst = np.where(hit.ravel(), caster.instance_id[f], 0).reshape(rows.shape)
        ok_i += int((v.instance[hit] == inst[hit]).sum())
        n_i += int(hit.sum())
    assert n_d > 0.4 * len(views) * CAM.width * CAM.height
    assert ok_d / n_d >= 0.99, ok_d / n_d
    assert ok_i / n_i >= 0.99, ok_i / n_i


def test_normals_on_slopes_match_the_ray_cast_face_normals(gl_platform):
    from swarmgen.config import DatasetConfig, RenderConfig
    from swarmgen.pipeline.render import close_renderers, job_scene, render_shard_data

    N, F, H, W = 3, 2, 40, 48
    traj = TrajectoryConfig(drones=N, frames=F, duration=F * 0.1, path=PathConfig(amplitude=(30.0, 30.0)),
                            camera=CameraConfig(width=W, height=H))
    cfg = DatasetConfig(seed=5, scene=replace(SMALL, traffic="parked"), trajectory=traj,
                        render=RenderConfig(frames_per_shard=F, modalities=("normals",)))
    try:
        data = render_shard_data(cfg, 0)
    finally:
        close_renderers()
    scene = job_scene(cfg)
    caster = RayCaster(scene)
    stored = data.extras["normals"].astype(np.float64)
    rows, cols = np.mgrid[0:H, 0:W]
    ang_all, tilt_all = [], []
    for f in range(F):
        for d in range(N):
            o, r, _ = pixel_rays(data.intrinsics, data.world_from_camera[f, d], rows.ravel(), cols.ravel())
            dist, face = caster.cast(o, r)
            n = np.cross(caster.e1[face], caster.e2[face])
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            n[np.einsum("ij,ij->i", n, r) > 0] *= -1
            inst = np.where(np.isfinite(dist), caster.instance_id[face], 0)
            same = (inst == data.instance[f, d].ravel()) & (inst > 0)
            want = n[same] @ data.world_from_camera[f, d, :3, :3]
            got = stored[f, d].reshape(-1, 3)[same]
            ang_all.append(np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", want, got)
                                                        / np.linalg.norm(got, axis=1), -1, 1))))
            tilt_all.append(np.degrees(np.arccos(np.clip(np.abs(n[same, 2]), 0, 1))))
    ang, tilt = np.concatenate(ang_all), np.concatenate(tilt_all)
    sloped = (tilt > 2.0) & (tilt < 60.0)  # ground on a slope (not walls)
    assert sloped.sum() > 500, sloped.sum()
    assert np.mean(ang[sloped] < 0.5) > 0.97, np.percentile(ang[sloped], [50, 99])
    assert np.mean(ang < 0.5) > 0.97
