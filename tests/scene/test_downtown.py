"""The ``downtown`` generator: content, ids and fine ids, ray-cast depth and ids under tall
buildings against a MuJoCo render, moving traffic on the road (downward ray casts on the
scene's own ground parts), no two vehicles overlapping (separating axes), the
lane-indexed conflict matrix against pairwise separating axes, determinism per seed,
glTF round trip, config errors and the scene file.

The helpers here (ids, ray casts, on-road, glTF, digest) are shared with test_rural.py.
"""

from __future__ import annotations

import io
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from swarmgen.config import CameraConfig, ConfigError, SceneConfig, from_dict, load_yaml, rng_for
from swarmgen.config.scene import DEFAULT_CLASSES, FINE_CLASSES, DowntownConfig, fine_class_id
from swarmgen.flight import camera_rotation, intrinsics, pixel_rays, world_from_camera
from swarmgen.scene import build_scene
from swarmgen.tools.raycast import TriangleCaster, interior_mask
from tests.support import scene_digest as digest

ROOT = Path(__file__).resolve().parents[2]
# a small map with more plazas and parking lots than the default, so that one seed shows every kind
SMALL = SceneConfig(generator="downtown", traffic="moving",
                    downtown=DowntownConfig(size=(260.0, 260.0), plaza_fraction=0.3, parking_lot_fraction=0.2))
CAM = CameraConfig(width=96, height=96)
TIMES = np.arange(0.0, 120.0, 0.5)


@pytest.fixture(scope="module")
def scene():
    return build_scene(SMALL, rng_for(0, "scene"))


# --------------------------------------------------------------------------- shared checks


def check_ids(scene, cfg):
    """Instance ids 1..N, valid classes, per-face fine ids whose coarse class (by name,
    from the table) is the part's class id in ``cfg``'s class table."""
    ids = [p.instance_id for p in scene.parts]
    assert sorted(ids) == list(range(1, len(ids) + 1))
    valid = {c.id for c in cfg.classes}
    coarse_of = {c.id: cfg.class_id(c.coarse) for c in FINE_CLASSES}
    table = scene.instance_table()
    for p in scene.parts:
        assert p.class_id in valid and table[p.instance_id] == p.class_id
        assert p.fine is not None and p.fine.shape == (len(p.faces),) and p.fine.dtype == np.uint8, p.name
        assert {coarse_of[int(f)] for f in np.unique(p.fine)} == {p.class_id}, p.name
        assert p.vertices.shape[1] == 3 and p.faces.max() < len(p.vertices)
        assert p.uv.shape == (len(p.vertices), 2) and np.all((p.uv >= 0) & (p.uv <= 1)), p.name
        assert p.texture in scene.textures


def fine_faces(scene, name: str) -> int:
    f = fine_class_id(name)
    return int(sum((p.fine == f).sum() for p in scene.parts))


class RayCaster(TriangleCaster):
    """Nearest hit on the scene's triangles (two-sided, float64), one box per part (as
    tests/render/test_backends.py); ``parts`` limits the triangles to those parts."""

    def __init__(self, scene, time=None, parts=None):
        keep = np.arange(len(scene.parts)) if parts is None else np.asarray(parts)
        verts = scene.part_vertices(time)
        tris = [verts[i][scene.parts[i].faces] for i in keep]
        counts = np.array([len(t) for t in tris])
        super().__init__(np.concatenate(tris).astype(np.float64), np.cumsum(counts) - counts, counts,
                         np.array([verts[i].min(0) for i in keep]) - 1e-3,
                         np.array([verts[i].max(0) for i in keep]) + 1e-3)
        self.part = np.repeat(keep, counts)
        self.class_id = np.array([scene.parts[i].class_id for i in keep]).repeat(counts)
        self.instance_id = np.array([scene.parts[i].instance_id for i in keep]).repeat(counts)


def ray_truth(scene, poses, cam=CAM):
    caster = RayCaster(scene)
    K = intrinsics(cam.width, cam.height, cam.fov)
    rows, cols = np.mgrid[0:cam.height, 0:cam.width]
    out = {k: [] for k in ("depth", "hit", "class_id", "instance_id", "interior")}
    for T in poses:
        o, d, per_metre = pixel_rays(K, T, rows.ravel(), cols.ravel())
        dist, face = caster.cast(o, d)
        depth = np.where(np.isfinite(dist), dist * per_metre, 0.0).reshape(rows.shape)
        hit = (depth > 0) & (depth < cam.far * 0.999)
        depth = np.where(hit, depth, 0.0)
        f = np.where(hit.ravel(), face, 0)
        out["depth"].append(depth)
        out["hit"].append(hit)
        out["class_id"].append(np.where(hit.ravel(), caster.class_id[f], 0).reshape(rows.shape))
        out["instance_id"].append(np.where(hit.ravel(), caster.instance_id[f], 0).reshape(rows.shape))
        out["interior"].append(interior_mask(depth, hit))
    return {k: np.stack(v) for k, v in out.items()}


def check_render_against_ray_cast(scene, poses, min_classes=4):
    """MuJoCo depth / class / instance against the independent ray cast (the tolerances
    of tests/render/test_backends.py)."""
    from swarmgen.render import make_renderer

    truth = ray_truth(scene, poses)
    r = make_renderer("mujoco", scene, CAM)
    try:
        views = [r.render(T) for T in poses]
    finally:
        r.close()
    assert truth["interior"].sum() > 0.4 * truth["hit"].size
    assert len(np.unique(truth["class_id"][truth["hit"]])) >= min_classes
    depth = np.stack([v.depth for v in views]).astype(np.float64)
    m = truth["interior"]
    err = np.abs(depth[m] - truth["depth"][m])
    assert np.mean(err <= 0.01 + 1e-3 * truth["depth"][m]) >= 0.99
    assert np.median(err) < 0.005
    hit = truth["hit"]
    seg = np.stack([v.segmentation for v in views])
    inst = np.stack([v.instance for v in views])
    assert np.mean(seg[hit] == truth["class_id"][hit]) >= 0.99
    assert np.mean(inst[hit] == truth["instance_id"][hit]) >= 0.99
    return truth


def ground_under(scene, xy: np.ndarray) -> np.ndarray:
    """(N,) index of the ground-textured part (roads, sidewalks, lots, fields...) straight
    below each point (N, 2), by a downward ray cast on those parts only; -1 where none."""
    ground = [i for i, p in enumerate(scene.parts) if p.texture == "ground"]
    caster = RayCaster(scene, parts=ground)
    o = np.column_stack([xy, np.full(len(xy), 50.0)])
    d = np.broadcast_to([0.0, 0.0, -1.0], o.shape)
    dist, face = caster.cast(o, np.ascontiguousarray(d))
    return np.where(np.isfinite(dist), caster.part[np.where(np.isfinite(dist), face, 0)], -1)


def check_traffic_on_road(scene, times=TIMES):
    """Every moving vehicle's box centre, at every time, lies over a road surface part
    (class road, named road_*); and the vehicles get somewhere."""
    tr = scene.traffic
    assert tr is not None and tr.moving.sum() >= 5
    st = tr.states(times)
    pos = st["position"][:, tr.moving]
    under = ground_under(scene, pos[..., :2].reshape(-1, 2))
    road = SceneConfig().class_id("road")
    ok = np.array([i >= 0 and scene.parts[i].class_id == road and scene.parts[i].name.startswith("road_")
                   for i in under])
    assert ok.all(), f"{(~ok).sum()} of {ok.size} centre samples off the road"
    dist = np.linalg.norm(np.diff(pos[..., :2], axis=0), axis=-1).sum(0)
    assert np.median(dist) > 50.0


def _footprints(pos, heading, size):
    L, W = size[..., 0] / 2, size[..., 1] / 2
    c, s = np.cos(heading), np.sin(heading)
    ax, ay = np.stack([c, s], -1), np.stack([-s, c], -1)
    return np.stack([pos[..., :2] + sx * L[..., None] * ax + sy * W[..., None] * ay
                     for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))], -2)


def _sat(a, b) -> bool:
    for poly in (a, b):
        for k in range(4):
            e = poly[(k + 1) % 4] - poly[k]
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def check_no_overlap(scene, times=TIMES[::2]):
    tr = scene.traffic
    st = tr.states(times)
    boxes = _footprints(st["position"], st["heading"], np.broadcast_to(tr.size, st["position"].shape))
    r = np.hypot(tr.size[:, 0], tr.size[:, 1]) / 2
    for f in range(len(times)):
        c = st["position"][f, :, :2]
        near = np.linalg.norm(c[:, None] - c[None], axis=-1) < r[:, None] + r[None]
        for i, j in zip(*np.nonzero(np.triu(near, 1))):
            if tr.moving[i] or tr.moving[j]:
                assert not _sat(boxes[f, i], boxes[f, j]), (times[f], i, j)


def check_gltf(scene):
    import trimesh

    from swarmgen.scene.export import gltf_bytes

    loaded = trimesh.load(io.BytesIO(gltf_bytes(scene)), file_type="glb", force="scene")
    assert sum(len(g.faces) for g in loaded.geometry.values()) == scene.n_triangles
    names = {c.name for c in scene.classes}
    assert {n.split("_")[0] for n in loaded.geometry} <= names


def check_modes_share_the_rest(cfg, seed=0):
    """Parked and moving traffic give the same scene but for the in-lane vehicles."""
    a = build_scene(replace(cfg, traffic="parked"), rng_for(seed, "scene"))
    b = build_scene(replace(cfg, traffic="moving"), rng_for(seed, "scene"))
    assert [p.name for p in a.parts] == [p.name for p in b.parts]
    for k in a.textures:
        np.testing.assert_array_equal(a.textures[k], b.textures[k])
    moving = set(b.traffic.moving_parts.tolist())
    for i, (p, q) in enumerate(zip(a.parts, b.parts)):
        np.testing.assert_array_equal(p.vertices, q.vertices)
        assert (i in moving) == (p.name.startswith("traffic_"))


# --------------------------------------------------------------------------- downtown


def test_ids_and_fine_ids(scene):
    check_ids(scene, SMALL)


def test_content(scene):
    names = [p.name for p in scene.parts]
    bid = SMALL.class_id("building")
    buildings = [p for p in scene.parts if p.class_id == bid]
    assert len(buildings) >= 15
    heights = np.array([p.vertices[:, 2].max() for p in buildings])
    assert heights.max() > 40 and np.std(heights) > 8
    footprints = np.array([np.ptp(p.vertices[:, 0]) * np.ptp(p.vertices[:, 1]) for p in buildings])
    assert np.std(footprints) > 50
    assert any(n.endswith("_l_shape") for n in names) and any(n.endswith("_stepped") for n in names)
    # flat roofs and rooftop units: flat_roof faces, the highest of a building's above its walls
    for p in buildings:
        wall = p.fine == fine_class_id("wall")
        roof = p.fine == fine_class_id("flat_roof")
        assert wall.any() and roof.any() and fine_faces(scene, "roof") == 0
        z = p.vertices[p.faces][..., 2]
        assert z[roof].max() > z[wall].max() + 1.0, p.name  # units stand on the roof
    assert any("_bed_" in n for n in names) and any("street_tree" in n for n in names)
    assert any("_parked_" in n for n in names) and any(n.startswith("traffic_") for n in names)
    assert fine_faces(scene, "sidewalk") and fine_faces(scene, "kerb") and fine_faces(scene, "parking")


def test_streets_have_four_lanes_each_way_two(scene):
    """The lanes of the graph lie 1.75 and 5.25 m right of a street centre line (the
    scene's road parts' centre lines), two per direction."""
    g = scene.traffic.sim.graph
    road = [p for p in scene.parts if p.name.startswith("road_")]
    widths = {round(float(min(np.ptp(p.vertices[:, 0]), np.ptp(p.vertices[:, 1]))), 3) for p in road}
    assert widths == {SMALL.downtown.road_width}
    offsets = set()
    for lane in g.lanes:
        seg = lane.segments[0]
        d = np.array(seg.direction)
        p = np.array(seg.start)
        axis = int(abs(d[1]) > 0.5)  # lanes along x have their street centre at some y
        centres = [(q.vertices[:, 1 - axis].min() + q.vertices[:, 1 - axis].max()) / 2 for q in road
                   if np.ptp(q.vertices[:, axis]) > np.ptp(q.vertices[:, 1 - axis])]
        c = min(centres, key=lambda v: abs(v - p[1 - axis]))
        right = np.array([d[1], -d[0]])
        offsets.add(round(float((p[1 - axis] - c) * right[1 - axis]), 6))
    assert offsets == {1.75, 5.25}


def test_depth_and_ids_under_tall_buildings(gl_platform, scene):
    """Views down onto and between the tallest buildings (from 25 m above the tallest
    roof to street level), checked pixel by pixel against the ray cast."""
    bid = SMALL.class_id("building")
    tall = sorted((p for p in scene.parts if p.class_id == bid), key=lambda p: -p.vertices[:, 2].max())[:3]
    roads = [p for p in scene.parts if p.name.startswith("road_")]
    poses = []
    for k, p in enumerate(tall):
        c = p.vertices.mean(0)
        top = p.vertices[:, 2].max()
        poses.append(world_from_camera([c[0] - 30, c[1] - 30, top + 25], camera_rotation(45 + 90 * k, -50, 0)))
        # from 10 m over the nearest street's centre line, looking up at the tower
        best = None
        for q in roads:
            lo, hi = q.vertices.min(0), q.vertices.max(0)
            along_x = hi[0] - lo[0] > hi[1] - lo[1]
            e = (np.clip(c[0], lo[0], hi[0]), (lo[1] + hi[1]) / 2) if along_x else \
                ((lo[0] + hi[0]) / 2, np.clip(c[1], lo[1], hi[1]))
            if best is None or np.hypot(*(np.array(e) - c[:2])) < np.hypot(*(best - c[:2])):
                best = np.array(e)
        yaw = np.degrees(np.arctan2(c[1] - best[1], c[0] - best[0]))
        poses.append(world_from_camera([best[0], best[1], 10.0], camera_rotation(yaw, 30, 0)))
    poses.append(world_from_camera([0, 0, 120.0], camera_rotation(0, -89, 0)))
    truth = check_render_against_ray_cast(scene, poses)
    assert np.mean(truth["class_id"][truth["hit"]] == bid) > 0.3


def test_moving_traffic_stays_on_the_road(scene):
    check_traffic_on_road(scene)


def test_vehicles_never_overlap(scene):
    check_no_overlap(scene)


def test_conflict_matrix_covers_separating_axes():
    """Every pair of movements whose swept rectangles intersect (pairwise separating
    axes, traffic._any_overlap) is a conflict; one lane per direction also covers the
    two-lane lanes.conflict_matrix."""
    from swarmgen.scene.lanes import _any_overlap, conflict_matrix
    from swarmgen.scene.roads import multilane_conflict_matrix, swept_rectangles

    C = multilane_conflict_matrix(3.5, 2, 10.1, 3.2)
    boxes = swept_rectangles(3.5, 2, 10.1, 3.2)
    ids = sorted(boxes)[::3]  # a third of the movements keeps the reference cheap
    for a in ids:
        for b in ids:
            if b >= a and _any_overlap(boxes[a], boxes[b]):
                assert C[a, b] and C[b, a], (a, b)
    assert 0.3 < C.mean() < 1.0  # not all True: parallel straights of both lanes do not conflict
    assert not C[16 * 0 + 0, 16 * 1 + 0]  # eastbound straight, centre lane vs kerb lane
    E = conflict_matrix(9.0, 10.1, 3.2)
    C1 = multilane_conflict_matrix(2.25, 1, 10.1, 3.2)
    assert np.all(C1[E]) and (C1 & ~E).sum() <= 0.1 * E.sum()


def test_same_seed_same_scene_other_seed_other():
    cfg = replace(SMALL, downtown=DowntownConfig(size=(180.0, 180.0)))
    a = build_scene(cfg, rng_for(3, "scene"))
    b = build_scene(cfg, rng_for(3, "scene"))
    c = build_scene(cfg, rng_for(4, "scene"))
    assert digest(a) == digest(b) != digest(c)


def test_traffic_modes_share_the_rest():
    check_modes_share_the_rest(replace(SMALL, downtown=DowntownConfig(size=(180.0, 180.0))))


def test_gltf_round_trip(scene):
    check_gltf(scene)


def test_shadows_are_baked_on_the_ground(scene):
    alb, sh = scene.textures["ground"].astype(float), scene.shadowed_textures["ground"].astype(float)
    dark = sh.sum(-1) < 0.8 * alb.sum(-1)
    # towers cast long shadows (clear_noon's sun is 50 degrees up: 34 m behind a 40 m tower)
    assert 0.05 < dark.mean() < 0.95 and np.all(sh <= alb + 1e-9)


def test_scene_file_is_the_default():
    cfg = load_yaml(SceneConfig, ROOT / "scenes" / "downtown.yaml")
    assert cfg == SceneConfig(generator="downtown")


@pytest.mark.parametrize("bad, message", [
    ({"size": [100, 100]}, "downtown.size"),
    ({"lanes_per_direction": 4}, "downtown.lanes_per_direction"),
    ({"building_height": [30, 10]}, "downtown.building_height"),
    ({"building_width": [10, 80]}, "downtown.building_width"),
    ({"plaza_fraction": 1.5}, "downtown.plaza_fraction"),
    ({"nope": 1}, "unknown key 'nope'"),
])
def test_bad_config_is_a_one_line_error(bad, message):
    with pytest.raises(ConfigError) as e:
        from_dict(SceneConfig, {"generator": "downtown", "downtown": bad}, "scene")
    assert message in str(e.value) and "\n" not in str(e.value)


def test_unknown_generator_lists_the_districts():
    with pytest.raises(ConfigError) as e:
        build_scene(SceneConfig(generator="uptown"), rng_for(0, "scene"))
    assert "downtown" in str(e.value) and "rural" in str(e.value) and "neighborhood" in str(e.value)


def test_classes_are_the_papers_five():
    assert tuple(c.name for c in SMALL.classes) == tuple(c.name for c in DEFAULT_CLASSES)
