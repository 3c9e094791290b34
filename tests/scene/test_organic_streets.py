"""The neighbourhood's ``organic`` street network (``neighborhood.streets: organic``):
the default scene unchanged, determinism per seed, cul-de-sacs, T-junctions and curved
streets measured on the built scene (its road graph and downward ray casts on its road
parts), no building on a road and no two lots overlapping (rasterised footprints of the
built triangles, OpenCV), moving traffic on the road surface (ray casts straight down
at the vehicles at many times, as tests/scene/test_rural.py), roads and lots on the
terrain, rendered depth and ids against the independent ray cast, glTF export, build
time, config errors, the scene file, and a render through the pipeline.

Truths come from the built geometry (tools/raycast.TriangleCaster, OpenCV rasters of the
parts' triangles), never from the generator's own bookkeeping."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_downtown import (  # noqa: E402
    RayCaster,
    check_gltf,
    check_ids,
    check_modes_share_the_rest,
    check_no_overlap,
    check_render_against_ray_cast,
    check_traffic_on_road,
    digest,
    ground_under,
)

from swarmgen.config import ConfigError, NeighborhoodConfig, SceneConfig, from_dict, load_yaml, rng_for
from swarmgen.config.scene import TerrainConfig, fine_class_id
from swarmgen.flight import camera_rotation, world_from_camera
from swarmgen.scene import build_scene

ROOT = Path(__file__).resolve().parents[2]
NB = NeighborhoodConfig(size=(300.0, 300.0), streets="organic", cars_per_road_km=40.0)
CFG = SceneConfig(neighborhood=NB, traffic="moving")
HILLY = replace(CFG, terrain=TerrainConfig(relief=20.0, scale=70.0))


@pytest.fixture(scope="module")
def scene():
    return build_scene(CFG, rng_for(0, "scene"))


@pytest.fixture(scope="module")
def hilly():
    return build_scene(HILLY, rng_for(1, "scene"))


def _node_degrees(graph) -> np.ndarray:
    """(N,) number of roads meeting at each node of the road graph: lanes ending there."""
    deg = np.zeros(len(graph.node_centre), int)
    for lane in graph.lanes:
        deg[lane.node] += 1
    return deg


# --------------------------------------------------------------------------- default unchanged


def test_default_is_the_grid_and_the_papers_scene_is_unchanged():
    from tests.scene.test_fine_classes import DIGESTS, scene_digest

    assert NeighborhoodConfig().streets == "grid"
    assert scene_digest(build_scene(SceneConfig(), rng_for(0, "scene"))) == DIGESTS["default"]


def test_same_seed_same_scene_other_seed_other():
    cfg = replace(CFG, neighborhood=replace(NB, size=(220.0, 220.0)))
    a, b = build_scene(cfg, rng_for(5, "scene")), build_scene(cfg, rng_for(5, "scene"))
    assert digest(a) == digest(b) != digest(build_scene(cfg, rng_for(6, "scene")))
    grid = build_scene(replace(cfg, neighborhood=replace(cfg.neighborhood, streets="grid")), rng_for(5, "scene"))
    assert digest(grid) != digest(a)


# --------------------------------------------------------------------------- the network


def test_cul_de_sacs_t_junctions_and_curves(scene):
    """From the built scene: dead-end nodes (one road) whose turning circle is road all
    round (rays straight down on a circle of 10 m about the node hit road parts), nodes
    where exactly three roads meet whose fourth side is no road, and lanes with arcs
    (their heading turns) that lie on the road parts."""
    g = scene.traffic.sim.graph
    deg = _node_degrees(g)
    dead, tee = np.flatnonzero(deg == 1), np.flatnonzero(deg == 3)
    assert len(dead) >= 1 and len(tee) >= 1
    rw = CFG.neighborhood.road_width
    ang = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], 1)
    for n in dead:  # a disc of road, wider than the street
        under = ground_under(scene, g.node_centre[n] + 10.0 * ring)
        assert all(u >= 0 and scene.parts[u].name.startswith("road_") for u in under), n
    axes = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], float)
    for n in tee:  # three arms of road, the fourth side kerb and sidewalk
        under = ground_under(scene, g.node_centre[n] + (rw / 2 + 1.0) * axes)
        on = [u >= 0 and scene.parts[u].name.startswith("road_") for u in under]
        assert sum(on) == 3, (n, on)
    arcs = [s for lane in g.lanes for s in lane.segments if s.kind == "arc"]
    turned = sum(s.length / s.radius for s in arcs)
    assert len(arcs) >= 10 and turned > 2 * np.pi  # several corners and bends
    pts = np.concatenate([lane.pose(np.linspace(0.05, lane.length - 0.05, 100))[0] for lane in g.lanes])
    under = ground_under(scene, pts)
    assert all(u >= 0 and scene.parts[u].name.startswith("road_") for u in under)
    # the road surface itself is curved: street pieces whose vertices stray more than
    # half a metre beyond the half width from their best-fit line (a straight piece: 0)
    def stray(p):
        v = p.vertices[:, :2] - p.vertices[:, :2].mean(0)
        axis = np.linalg.svd(v, full_matrices=False)[2][0]
        return np.abs(v @ np.array([-axis[1], axis[0]])).max() - rw / 2

    bent = [stray(p) > 0.5 for p in scene.parts if p.name.startswith("road_") and not p.name.startswith("road_node")]
    assert sum(bent) >= 5


def test_ids_and_fine_ids(scene):
    check_ids(scene, CFG)
    fines = set(np.unique(np.concatenate([p.fine for p in scene.parts])).tolist())
    for name in ("road", "sidewalk", "kerb", "driveway", "lawn", "wall", "roof", "crown", "bare_ground"):
        assert fine_class_id(name) in fines, name


def _raster(parts, lo, res, shape, erode=0) -> np.ndarray:
    """(H, W) uint8 coverage of the xy projection of ``parts``' triangles, ``res`` m/px."""
    m = np.zeros(shape, np.uint8)
    for p in parts:
        tri = p.vertices[p.faces][..., :2]
        px = np.round((tri - lo) / res * 16).astype(np.int32)
        cv2.fillPoly(m, list(px), 1, lineType=cv2.LINE_8, shift=4)
    if erode:
        m = cv2.erode(m, np.ones((2 * erode + 1, 2 * erode + 1), np.uint8))
    return m


def test_no_building_on_a_road_and_lots_do_not_overlap(scene):
    """Rasterised at 10 cm: building footprints (every building face projected) share
    no pixel with the road class (carriageways, turning circles, sidewalks, kerbs); lawn
    and driveway parts share none with roads; lawns share none with each other (each
    lawn eroded by one pixel: neighbours meet edge to edge)."""
    res = 0.1
    W, H = CFG.neighborhood.size
    lo = np.array([-W / 2, -H / 2])
    shape = (int(H / res), int(W / res))
    road = _raster([p for p in scene.parts if p.class_id == CFG.class_id("road")], lo, res, shape)
    build = [p for p in scene.parts if p.class_id == CFG.class_id("building")]
    assert len(build) >= 30
    assert not np.any(road & _raster(build, lo, res, shape))
    lawns = [p for p in scene.parts if p.name.endswith("_lawn")]
    drives = [p for p in scene.parts if p.name.endswith("_driveway")]
    assert len(lawns) >= 30 and len(drives) >= 10
    assert not np.any(cv2.erode(road, np.ones((3, 3), np.uint8)) & _raster(lawns + drives, lo, res, shape, 1))
    count = np.zeros(shape, np.uint16)
    for p in lawns:
        count += _raster([p], lo, res, shape, 1)
    assert count.max() <= 1
    # nor do the streets' own parts (carriageway pieces, crossings, turning circles,
    # sidewalks): they meet edge to edge
    count[:] = 0
    for p in scene.parts:
        if p.class_id == CFG.class_id("road"):
            count += _raster([p], lo, res, shape, 1)
    assert count.max() <= 1
    # a house stands on its own lawn
    for p in build:
        c = p.vertices[:, :2].mean(0)
        u = ground_under(scene, c[None])[0]
        assert u >= 0 and scene.parts[u].name.endswith(("_lawn", "_driveway")), p.name


def test_moving_traffic_stays_on_the_road(scene):
    check_traffic_on_road(scene)


def test_vehicles_seen_from_above_at_their_positions(scene):
    """Straight down at every moving vehicle's centre at several times, on the whole
    scene at that time: the hit is the vehicle itself (or a street tree's crown over it,
    rarely), and with vehicles and trees left out, a road part."""
    tr = scene.traffic
    road = CFG.class_id("road")
    own = veg = n = 0
    for t in (0.0, 15.0, 40.0, 80.0):
        caster = RayCaster(scene, time=t)
        pos = tr.states([t])["position"][0, tr.moving, :2]
        o = np.column_stack([pos, np.full(len(pos), 80.0)])
        dist, face = caster.cast(o, np.ascontiguousarray(np.broadcast_to([0.0, 0.0, -1.0], o.shape)))
        assert np.isfinite(dist).all()
        hit_inst = caster.instance_id[face]
        want = tr.instance_id[tr.moving]
        own += int((hit_inst == want).sum())
        veg += int((caster.class_id[face] == CFG.class_id("vegetation")).sum())
        n += len(pos)
        under = ground_under(scene, pos)
        assert all(scene.parts[u].class_id == road for u in under)
    assert own + veg == n and own >= 0.85 * n


def test_vehicles_never_overlap(scene):
    check_no_overlap(scene)


def test_traffic_modes_share_the_rest():
    check_modes_share_the_rest(replace(CFG, neighborhood=replace(NB, size=(220.0, 220.0))))


def test_depth_and_ids_against_ray_cast(gl_platform, scene):
    g = scene.traffic.sim.graph
    deg = _node_degrees(g)
    dead = g.node_centre[np.flatnonzero(deg == 1)[0]]
    tee = g.node_centre[np.flatnonzero(deg == 3)[0]]
    poses = [world_from_camera([dead[0] - 30, dead[1] - 30, 40.0], camera_rotation(45, -50, 0)),
             world_from_camera([tee[0], tee[1] - 40, 45.0], camera_rotation(90, -45, 0)),
             world_from_camera([0, 0, 70.0], camera_rotation(30, -70, 0)),
             world_from_camera([-90, 20, 50.0], camera_rotation(-20, -40, 0))]
    check_render_against_ray_cast(scene, poses)


def test_gltf_round_trip(scene):
    check_gltf(scene)


def test_shadows_are_baked_on_the_ground(scene):
    alb, sh = scene.textures["ground"].astype(float), scene.shadowed_textures["ground"].astype(float)
    dark = sh.sum(-1) < 0.8 * alb.sum(-1)
    assert 0.01 < dark.mean() < 0.5 and np.all(sh <= alb + 1e-9)


# --------------------------------------------------------------------------- terrain


def test_on_terrain_roads_and_lots_follow_the_field(hilly):
    from swarmgen.scene.terrain import scene_ground

    t = scene_ground(hilly)
    kerb = HILLY.neighborhood.kerb_height
    roads = [p for p in hilly.parts if p.name.startswith("road_")]
    v = np.concatenate([p.vertices for p in roads])
    assert np.abs(v[:, 2] - (t.height(v[:, :2]) + 0.03)).max() < 1e-9
    assert np.ptp(v[:, 2]) > 5.0  # they climb and fall
    for p in hilly.parts:
        if p.name.endswith("_lawn"):
            assert np.abs(p.vertices[:, 2] - t.height(p.vertices[:, :2]) - 0.02).max() < 1e-9, p.name
        if p.name.endswith("_sidewalk"):
            top = p.vertices[p.faces][p.fine == fine_class_id("sidewalk")].reshape(-1, 3)  # tops, not kerbs
            d = top[:, 2] - t.height(top[:, :2])
            assert np.all(d < kerb + 1e-9) and np.all(d > -0.3 - 1e-9)
    # between vertices too: rays straight down on road parts hit road near the field + 3 cm
    caster = RayCaster(hilly, parts=[i for i, p in enumerate(hilly.parts) if p.texture == "ground"])
    rng = np.random.default_rng(0)
    xy = np.concatenate([rng.uniform(p.vertices[:, :2].min(0), p.vertices[:, :2].max(0), (10, 2)) for p in roads])
    o = np.column_stack([xy, np.full(len(xy), 500.0)])
    dist, face = caster.cast(o, np.ascontiguousarray(np.broadcast_to([0.0, 0.0, -1.0], o.shape)))
    on = np.array([hilly.parts[caster.part[f]].name.startswith("road_") for f in face])
    err = (500.0 - dist[on]) - (t.height(xy[on]) + 0.03)
    assert on.mean() > 0.5 and np.median(np.abs(err)) < 0.02 and np.abs(err).max() < 0.12


def test_on_terrain_moving_traffic_stays_on_the_road(hilly):
    check_traffic_on_road(hilly)
    check_ids(hilly, HILLY)


def test_on_terrain_depth_and_ids_against_ray_cast(gl_platform, hilly):
    poses = [world_from_camera([0, -60, 50.0], camera_rotation(90, -50, 0)),
             world_from_camera([60, 40, 45.0], camera_rotation(200, -45, 0))]
    check_render_against_ray_cast(hilly, poses)


def test_gltf_on_terrain(hilly):
    check_gltf(hilly)


# --------------------------------------------------------------------------- config, speed, pipeline


def test_build_time_at_the_default_map():
    cfg = SceneConfig(neighborhood=NeighborhoodConfig(streets="organic"), traffic="moving",
                      terrain=TerrainConfig(relief=30.0))
    t0 = time.process_time()  # CPU seconds: the machine is shared
    s = build_scene(cfg, rng_for(0, "scene"))
    cpu = time.process_time() - t0
    assert cpu <= 10.0, cpu
    assert sum(p.name.endswith("_house") for p in s.parts) > 60


def test_bad_streets_is_a_one_line_error():
    with pytest.raises(ConfigError) as e:
        from_dict(SceneConfig, {"neighborhood": {"streets": "spiral"}}, "scene")
    assert "neighborhood.streets" in str(e.value) and "organic" in str(e.value) and "\n" not in str(e.value)


def test_scene_file():
    cfg = load_yaml(SceneConfig, ROOT / "scenes" / "organic.yaml")
    assert cfg.generator == "neighborhood" and cfg.neighborhood.streets == "organic"
    assert cfg.neighborhood.size == NeighborhoodConfig().size


def test_renders_through_the_pipeline(tmp_path):
    from swarmgen.config import CameraConfig, DatasetConfig, PathConfig, RenderConfig, TrajectoryConfig
    from swarmgen.pipeline.render import render_dataset
    from swarmgen.store import load_manifest, read_shard

    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0), streets="organic"), traffic="moving")
    traj = TrajectoryConfig(drones=2, frames=2, path=PathConfig(amplitude=(30.0, 30.0)),
                            camera=CameraConfig(width=48, height=40))
    cfg = DatasetConfig(seed=2, scene=scene, trajectory=traj, render=RenderConfig(frames_per_shard=2))
    summary = render_dataset(cfg, tmp_path / "d", progress=False)
    assert summary.views == 4
    m = load_manifest(tmp_path / "d")
    data = read_shard(tmp_path / "d" / m.shards[0]["file"])
    assert data.rgb.shape[-3:] == (40, 48, 3)
    assert np.isin(CFG.class_id("road"), data.segmentation)
    assert np.all((data.depth == 0) == (data.instance == 0))
    # the shard's scene is the organic one
    import json

    assert json.loads(data.attrs["config"])["scene"]["neighborhood"]["streets"] == "organic"
