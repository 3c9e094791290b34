"""Terrain under the ``downtown`` and ``rural`` districts (docs/terrain.md, docs/districts.md).

With ``terrain.relief`` 0 both generators build the scenes they built before terrain
reached them, byte for byte (digests recorded from the code before the change).  On
hills, truths independent of the generators: the field rebuilt from the config and
seed alone (terrain.scene_terrain), float64 ray casts of the built scene
(tools/raycast.py) against MuJoCo's depth and ids, a dense sampling of the ground under
every building's foundation, rendered segmentation around moving vehicles, trimesh's
glTF loader, and the pipeline's cameras against the field.
"""

from __future__ import annotations

import re
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_downtown import TIMES, RayCaster, check_gltf, check_render_against_ray_cast, check_traffic_on_road  # noqa: E402
from test_terrain import _caster, _down  # noqa: E402

from swarmgen.config import CameraConfig, PathConfig, SceneConfig, TrajectoryConfig, load_yaml, rng_for
from swarmgen.config.scene import DowntownConfig, RuralConfig, TerrainConfig
from swarmgen.flight import camera_rotation, intrinsics, pixel_rays, world_from_camera
from swarmgen.scene import build_scene
from swarmgen.scene.terrain import scene_ground, scene_terrain
from swarmgen.tools.raycast import interior_mask
from tests.support import scene_digest

ROOT = Path(__file__).resolve().parents[2]

#: sha256 of the default-size maps, moving traffic, scene seed 1 (scene_digest below),
#: recorded from the flat-only generators (commit 2f197d4) before terrain reached them
FLAT_DIGESTS = {"downtown": "660eb32ac347fe223c97ce7c20572740273add78f7c6635c310c4d68c2747844",
                "rural": "555d0efe660222f5e38cbc24695783304ad6ebd04ce3aa7a0a42d9a4b7feef3b"}


@pytest.mark.parametrize("generator, terrain", [
    ("downtown", TerrainConfig()), ("rural", TerrainConfig()),
    ("rural", TerrainConfig(relief=0.0, scale=55.0, cell=2.0)),  # relief 0 whatever the other keys
], ids=["downtown", "rural", "rural-relief0-other-keys"])
def test_flat_districts_unchanged(generator, terrain):
    s = build_scene(SceneConfig(generator=generator, traffic="moving", terrain=terrain), rng_for(1, "scene"))
    assert scene_digest(s) == FLAT_DIGESTS[generator]


# ----------------------------------------------------------------------------- hilly districts

HILLS = TerrainConfig(relief=20.0, scale=70.0)  # steep: grades up to ~40 %
CONFIGS = {
    "downtown": SceneConfig(generator="downtown", traffic="moving", terrain=HILLS,
                            downtown=DowntownConfig(size=(260.0, 260.0), plaza_fraction=0.3,
                                                    parking_lot_fraction=0.2)),
    "rural": SceneConfig(generator="rural", traffic="moving", terrain=HILLS,
                         rural=RuralConfig(size=(320.0, 320.0), cars_per_road_km=24.0)),
}
#: height of a ground surface above the field: downtown lots stand on the block slab
PAD_BASE = {"downtown": CONFIGS["downtown"].downtown.kerb_height, "rural": 0.0}
Z_ROAD = {"downtown": 0.03, "rural": 0.04}
SEED = 2


def _size(cfg):
    return cfg.downtown.size if cfg.generator == "downtown" else cfg.rural.size


def field_of(cfg, seed=SEED):
    """The scene's height field rebuilt from the config and the seed alone."""
    W, H = _size(cfg)
    return scene_terrain(cfg.terrain, (-W / 2, -H / 2, W / 2, H / 2), rng_for(seed, "scene"))


@pytest.fixture(scope="module", params=sorted(CONFIGS))
def hilly(request):
    """(generator name, config, hilly scene, flat scene of the same seed)."""
    cfg = CONFIGS[request.param]
    return (request.param, cfg, build_scene(cfg, rng_for(SEED, "scene")),
            build_scene(replace(cfg, terrain=TerrainConfig()), rng_for(SEED, "scene")))


def test_relief_is_a_config_of_these_generators():
    for gen in ("downtown", "rural"):
        assert SceneConfig(generator=gen).terrain.relief == 0  # the generators' default stays flat
        SceneConfig(generator=gen, terrain=TerrainConfig(relief=10.0))  # no error


def test_plan_is_the_flat_scenes(hilly):
    """Same parts in plan: every flat part is in the hilly scene under its name, or, for
    ground surfaces, as tiles ``<name>_<col>_<row>`` / road pieces ``<name>_<j>`` covering
    the same rectangle; buildings' and vehicles' footprints are where they were."""
    gen, cfg, s, flat = hilly
    hp = {p.name: p for p in s.parts}
    used = set()
    for p in flat.parts:
        if p.name == "fields":
            continue
        if p.texture == "ground":
            pat = re.compile(re.escape(p.name) + r"(_\d+){0,2}$")
            group = [q for n, q in hp.items() if pat.match(n) and q.texture == "ground"]
            assert group, p.name
            used |= {q.name for q in group}
            v = np.concatenate([q.vertices for q in group])
            np.testing.assert_allclose(v[:, :2].min(0), p.vertices[:, :2].min(0), atol=1e-6, err_msg=p.name)
            np.testing.assert_allclose(v[:, :2].max(0), p.vertices[:, :2].max(0), atol=1e-6, err_msg=p.name)
        else:
            q = hp[p.name]
            used.add(q.name)
            assert q.class_id == p.class_id
            if p.class_id == cfg.class_id("building"):  # the foundation lies inside the footprint
                np.testing.assert_allclose(q.vertices[:, :2].min(0), p.vertices[:, :2].min(0), atol=1e-6)
                np.testing.assert_allclose(q.vertices[:, :2].max(0), p.vertices[:, :2].max(0), atol=1e-6)
    assert used == {p.name for p in s.parts if p.name != "fields"}  # nothing else
    np.testing.assert_array_equal(s.traffic.origin[:, [0, 1, 3]], flat.traffic.origin[:, [0, 1, 3]])
    np.testing.assert_array_equal(s.traffic.moving, flat.traffic.moving)


def test_ground_parts_are_a_few_hundred_triangles(hilly):
    gen, cfg, s, _ = hilly
    ground = [p for p in s.parts if p.texture == "ground"]
    big = max(len(p.faces) for p in ground if not (gen == "downtown" and p.name.startswith("road_")))
    assert big <= 400, big  # tiles 200, rural road pieces ~200, block slabs' frame and rim ~300
    if gen == "downtown":  # a street the map's width, 4 cells across (as the neighbourhood's roads)
        assert max(len(p.faces) for p in ground if p.name.startswith("road_")) <= 2 * 4 * 70


def test_roads_and_land_follow_the_field(hilly):
    """Road vertices lie on the field + their height; vertical rays anywhere on a road
    or on the land (downtown: the blocks' tops, rural: the crop fields) hit it at the
    field's height within a few centimetres (the surfaces interpolate the field
    linearly between vertices <= 4 m apart), among all ground surfaces (none pokes
    through another)."""
    gen, cfg, s, _ = hilly
    t = field_of(cfg)
    roads = [p for p in s.parts if p.name.startswith("road_")]
    v = np.concatenate([p.vertices for p in roads])
    assert np.abs(v[:, 2] - (t.height(v[:, :2]) + Z_ROAD[gen])).max() < 1e-9
    ground = [p for p in s.parts if p.texture == "ground"]
    caster, part = _caster(ground)
    rng = np.random.default_rng(0)
    land = "_sidewalk" if gen == "downtown" else "_field"
    for group, dz in ((roads, Z_ROAD[gen]), ([p for p in s.parts if land in p.name], PAD_BASE[gen])):
        xy = []
        for p in group:
            lo, hi = p.vertices[:, :2].min(0), p.vertices[:, :2].max(0)
            xy.append(rng.uniform(lo + 0.05, hi - 0.05, (30, 2)))
        xy = np.concatenate(xy)
        z, face = _down(caster, xy)
        names = {p.name for p in group}
        on = np.array([ground[i].name in names for i in part[face]])
        # a rural road's parts are strips along curves (their boxes hold land too);
        # downtown's block tops carry beds and parking lots
        assert on.mean() > 0.5, on.mean()
        err = z[on] - (t.height(xy[on]) + dz)
        assert np.median(np.abs(err)) < 0.02 and np.abs(err).max() < 0.1, (gen, np.abs(err).max())
    assert np.ptp(t.height(v[:, :2])) > 8.0  # the roads climb and fall


def test_buildings_sit_on_the_ground(hilly):
    """Each building stands on a level pad: its walls start between 5 cm below and 3 cm
    above the highest ground under its foundation (sampled on a 15 x 15 grid of the
    foundation's bottom rectangle; the pad is the highest of 5 x 5 samples of the walls'
    box, 5 cm wider than the foundation on each side, so on a 40 % grade up to 2 cm
    above), and the foundation reaches at least 25 cm below the lowest ground under it:
    no gap under a building and none buried beyond 5 cm."""
    gen, cfg, s, _ = hilly
    t = field_of(cfg)
    n, lift = 0, []
    for p in s.parts:
        if p.class_id != cfg.class_id("building"):
            continue
        z = np.unique(np.round(p.vertices[:, 2], 9))
        bottom, pad = z[0], z[1]
        foot = p.vertices[np.abs(p.vertices[:, 2] - bottom) < 1e-9, :2]
        c = foot.mean(0)
        corners = np.unique(np.round(foot, 9), axis=0)
        corners = corners[np.argsort(np.arctan2(*(corners - c).T[::-1]))]
        assert len(corners) == 4, p.name  # the foundation's bottom: a rectangle
        u = np.linspace(0, 1, 15)
        U, V = np.meshgrid(u, u)
        a, b_, c_, d = corners
        g = ((1 - U) * (1 - V))[..., None] * a + (U * (1 - V))[..., None] * b_ + (U * V)[..., None] * c_ \
            + ((1 - U) * V)[..., None] * d
        ground = t.height(g.reshape(-1, 2)) + PAD_BASE[gen]
        assert -0.05 <= pad - ground.max() <= 0.03, (p.name, pad - ground.max())
        assert bottom < ground.min() - 0.25, (p.name, bottom - ground.min())
        n += 1
        lift.append(pad - ground.min())
    assert n >= 8
    assert max(lift) > 1.0  # on the hills some pads stand well above the ground's low side


def test_vehicles_stand_and_drive_on_the_road(hilly):
    """Every vehicle, parked or moving, at 0, 10 and 25 s: its frame's ground level is
    on the surface under its reference point within the level frame's tilt (grade x
    reach) + 2 cm; moving ones are over a road part from above (check_traffic_on_road,
    at every 0.5 s for 2 minutes) and get somewhere."""
    gen, cfg, s, _ = hilly
    tr = s.traffic
    t = field_of(cfg)
    fixed = [p for p in s.parts if p.texture == "ground"]
    caster, part = _caster(fixed)
    climbs = []
    for time_s in (0.0, 10.0, 25.0):
        verts = s.part_vertices(time_s)
        st = tr.states([time_s])
        for v in range(len(tr.part_index)):
            pv = verts[tr.part_index[v]]
            c = st["position"][0, v, :2]
            z, face = _down(caster, c[None])
            reach = tr.size[v, 0] / 2 + abs(tr.centre_local[v, 0])
            grade = np.abs(t.gradient(c[None])[0]).max()
            bottom = pv[:, 2].min() - (tr.centre_local[v, 2] - tr.size[v, 2] / 2)
            assert abs(bottom - z[0]) < grade * reach + 0.02, (time_s, v, bottom, z[0])
            assert abs(st["position"][0, v, 2] - (pv[:, 2].min() + pv[:, 2].max()) / 2) < 0.05
            if tr.moving[v]:
                climbs.append(z[0])
    assert np.ptp(climbs) > 4.0
    check_traffic_on_road(s, TIMES[::2])


def test_vehicles_on_road_pixels_over_time(gl_platform, hilly):
    """Rendered from 25 m straight above moving vehicles at three times (0.18 m a
    pixel): the pixel at the vehicle's centre shows the vehicle, and points 0.35 m
    beyond its left and right sides (at mid-length, within its lane) show road."""
    from swarmgen.render import make_renderer

    gen, cfg, s, _ = hilly
    tr = s.traffic
    cam = CameraConfig(width=128, height=128, fov=50.0)
    K = intrinsics(cam.width, cam.height, cam.fov)
    r = make_renderer("mujoco", s, cam)
    road, checked, ok_c, ok_side = cfg.class_id("road"), 0, 0, 0
    try:
        for time_s in (3.0, 17.0, 41.0):
            st = tr.states([time_s])
            for v in np.flatnonzero(tr.moving)[:12]:
                p, hd = st["position"][0, v], st["heading"][0, v]
                T = world_from_camera(p + (0, 0, 25.0), camera_rotation(float(np.degrees(hd)), -90.0, 0.0))
                view = r.render(T, time=time_s)
                left = np.array([-np.sin(hd), np.cos(hd), 0.0]) * (tr.size[v, 1] / 2 + 0.35)
                pts = np.stack([p, p + left, p - left])
                pts[1:, 2] = field_of(cfg).height(pts[1:, :2]) + Z_ROAD[gen]
                X = (np.linalg.inv(T) @ np.column_stack([pts, np.ones(3)]).T)[:3]
                uv = (K @ X)[:2] / X[2]
                col, row = np.floor(uv).astype(int)
                inst = view.instance[row[0], col[0]]
                checked += 1
                if inst != tr.instance_id[v]:
                    continue  # under a street tree's crown
                ok_c += 1
                ok_side += int(np.sum(view.segmentation[row[1:], col[1:]] == road))
    finally:
        r.close()
    assert checked >= 15 and ok_c >= 0.8 * checked, (ok_c, checked)
    assert ok_side >= 0.95 * 2 * ok_c, (ok_side, ok_c)


def _poses(gen, s, t):
    """Views for the render check: downtown, down onto and up at the tallest buildings
    (25 m over the roof; 10 m over the nearest street point, looking up at 30 deg) and
    one steep view; rural, oblique views 40 m above the ground and one low along a slope."""
    if gen == "rural":
        out = []
        for x, y, yaw, pitch, up in ((-60, -60, 45, -35, 40), (50, -30, 135, -45, 40), (0, 60, 250, -30, 40),
                                     (-50, 40, -30, -60, 40), (20, -90, 90, -15, 12)):
            out.append(world_from_camera([x, y, float(t.height(np.array([x, y]))) + up],
                                         camera_rotation(float(yaw), float(pitch), 0.0)))
        return out
    bid = SceneConfig().class_id("building")
    tall = sorted((p for p in s.parts if p.class_id == bid), key=lambda p: -p.vertices[:, 2].max())[:3]
    roads = [p for p in s.parts if p.name.startswith("road_")]
    out = []
    for k, p in enumerate(tall):
        c = p.vertices.mean(0)
        top = p.vertices[:, 2].max()
        out.append(world_from_camera([c[0] - 30, c[1] - 30, top + 25], camera_rotation(45 + 90 * k, -50, 0)))
        best = None
        for q in roads:
            lo, hi = q.vertices.min(0), q.vertices.max(0)
            along_x = hi[0] - lo[0] > hi[1] - lo[1]
            e = (np.clip(c[0], lo[0], hi[0]), (lo[1] + hi[1]) / 2) if along_x else \
                ((lo[0] + hi[0]) / 2, np.clip(c[1], lo[1], hi[1]))
            if best is None or np.hypot(*(np.array(e) - c[:2])) < np.hypot(*(best - c[:2])):
                best = np.array(e)
        yaw = np.degrees(np.arctan2(c[1] - best[1], c[0] - best[0]))
        z = float(t.height(best)) + 10.0
        out.append(world_from_camera([best[0], best[1], z], camera_rotation(yaw, 30, 0)))
    out.append(world_from_camera([0, 0, 140.0], camera_rotation(0, -70, 0)))
    return out


def test_depth_and_ids_on_slopes_and_under_tall_buildings(gl_platform, hilly):
    gen, cfg, s, _ = hilly
    truth = check_render_against_ray_cast(s, _poses(gen, s, field_of(cfg)))
    if gen == "downtown":
        assert np.mean(truth["class_id"][truth["hit"]] == cfg.class_id("building")) > 0.3


def test_scene_ground_is_the_field(hilly):
    gen, cfg, s, _ = hilly
    xy = np.random.default_rng(0).uniform(-100, 100, (50, 2))
    np.testing.assert_array_equal(scene_ground(s).height(xy), field_of(cfg).height(xy))
    assert np.ptp(field_of(cfg).height(xy)) > 5.0


def test_deterministic_per_seed(hilly):
    gen, cfg, s, _ = hilly
    assert scene_digest(build_scene(cfg, rng_for(SEED, "scene"))) == scene_digest(s)
    assert scene_digest(build_scene(cfg, rng_for(SEED + 1, "scene"))) != scene_digest(s)


def test_gltf_export(hilly):
    check_gltf(hilly[2])


@pytest.mark.parametrize("generator", ["downtown", "rural"])
def test_build_time_at_the_default_map(generator):
    cfg = SceneConfig(generator=generator, traffic="moving", terrain=TerrainConfig(relief=24.0))
    t0 = time.process_time()  # CPU seconds: the machine is shared
    s = build_scene(cfg, rng_for(0, "scene"))
    cpu = time.process_time() - t0
    assert cpu <= 10.0, cpu
    assert np.ptp(scene_ground(s).height(s.parts[-1].vertices[:, :2])) >= 0.0


def test_rural_hills_scene_file():
    cfg = load_yaml(SceneConfig, ROOT / "scenes" / "rural_hills.yaml")
    assert cfg.generator == "rural" and cfg.terrain.relief > 0
    assert replace(cfg, terrain=TerrainConfig(), traffic=SceneConfig().traffic) == SceneConfig(generator="rural")


def test_drones_fly_above_rural_hills(gl_platform):
    """A tiny render through the pipeline (render_shard_data) with
    ``altitude_reference: terrain`` over hilly farmland: every camera is its path's
    altitude above the field under it, and the stored depth and instance ids agree with
    a ray cast of the views."""
    from swarmgen.config import DatasetConfig, RenderConfig
    from swarmgen.flight import plan_flight
    from swarmgen.pipeline.render import close_renderers, job_scene, render_shard_data

    N, F, H, W = 3, 2, 40, 48
    scene_cfg = replace(CONFIGS["rural"], traffic="parked")
    traj = TrajectoryConfig(drones=N, frames=F, duration=F * 0.1,
                            path=PathConfig(amplitude=(60.0, 60.0), altitude=35.0, altitude_amplitude=5.0,
                                            altitude_reference="terrain"),
                            camera=CameraConfig(width=W, height=H))
    cfg = DatasetConfig(seed=SEED, scene=scene_cfg, trajectory=traj, render=RenderConfig(frames_per_shard=F))
    try:
        data = render_shard_data(cfg, 0)
    finally:
        close_renderers()
    t = field_of(scene_cfg)
    datum = plan_flight(replace(traj, path=replace(traj.path, altitude_reference="datum")),
                        rng_for(SEED, "flight"))
    pos = data.world_from_camera[..., :3, 3]
    np.testing.assert_allclose(pos[..., :2], datum.positions[:F, :, :2], atol=1e-9)
    np.testing.assert_allclose(pos[..., 2] - t.height(pos[..., :2]), datum.positions[:F, :, 2], atol=1e-6)
    assert np.ptp(t.height(pos[..., :2])) > 1.0  # the ground under the swarm is not level
    caster = RayCaster(job_scene(cfg))
    rows, cols = np.mgrid[0:H, 0:W]
    ok_i = ok_d = n_d = n = 0
    for f in range(F):
        for d in range(N):
            o, r, per_metre = pixel_rays(data.intrinsics, data.world_from_camera[f, d], rows.ravel(), cols.ravel())
            dist, face = caster.cast(o, r)
            hit = np.isfinite(dist)
            inst = np.where(hit, caster.instance_id[np.where(hit, face, 0)], 0)
            ok_i += int((inst == data.instance[f, d].ravel()).sum())
            n += inst.size
            depth = np.where(hit, dist * per_metre, 0.0).reshape(H, W)
            inner = interior_mask(depth, hit.reshape(H, W))
            err = np.abs(data.depth[f, d].astype(np.float64)[inner] - depth[inner])
            ok_d += int((err <= 0.01 + 1e-3 * depth[inner]).sum())
            n_d += int(inner.sum())
    assert ok_i / n >= 0.99 and n_d > 0.5 * n and ok_d / n_d >= 0.99, (ok_i / n, ok_d / n_d)
