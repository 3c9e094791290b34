"""Moving traffic: vehicles stay on the roads, never overlap, move continuously, and a
pose is a pure function of (scene, time).  Truths come from the scene's own geometry
(road parts' rectangles) and an independent separating-axis box test, not from the
road graph or the simulation."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import ConfigError, NeighborhoodConfig, SceneConfig, TrafficConfig, from_dict
from swarmgen.scene import build_scene

TIMES = np.arange(0.0, 240.0, 0.5)  # four minutes of flight


def scene_for(mode, size=300.0, seed=0, **traffic):
    cfg = SceneConfig(neighborhood=NeighborhoodConfig(size=(size, size)), traffic=TrafficConfig(mode=mode, **traffic))
    return build_scene(cfg, np.random.default_rng(seed))


@pytest.fixture(scope="module")
def moving():
    return scene_for("moving")


@pytest.fixture(scope="module")
def track(moving):
    """(position (F, V, 3), heading (F, V), velocity (F, V, 3)) of the moving vehicles."""
    tr = moving.traffic
    st = tr.states(TIMES)
    m = tr.moving
    return st["position"][:, m], st["heading"][:, m], st["velocity"][:, m], tr.size[m]


def footprint(pos, heading, size, shrink=0.0):
    """(..., 4, 2) corners of the oriented footprint boxes (length along heading)."""
    L, W = (size[..., 0] - 2 * shrink) / 2, (size[..., 1] - 2 * shrink) / 2
    c, s = np.cos(heading), np.sin(heading)
    ax = np.stack([c, s], -1)
    ay = np.stack([-s, c], -1)
    corners = [(1, 1), (1, -1), (-1, -1), (-1, 1)]
    return np.stack([pos[..., :2] + sx * L[..., None] * ax + sy * W[..., None] * ay for sx, sy in corners], -2)


def overlap(a, b) -> bool:
    """Separating-axis test of two convex quadrilaterals (4, 2): True if they intersect."""
    for poly in (a, b):
        for k in range(4):
            e = poly[(k + 1) % 4] - poly[k]
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def road_rects(scene, names=("road_",)):
    """(R, 4) x0, y0, x1, y1 of the road-class parts whose name starts with ``names``."""
    road = SceneConfig().class_id("road")
    out = []
    for p in scene.parts:
        if p.class_id == road and p.name.startswith(names):
            lo, hi = p.vertices.min(0), p.vertices.max(0)
            out.append((lo[0], lo[1], hi[0], hi[1]))
    return np.array(out)


def inside_any(points, rects, tol=0.05):
    """(N,) bool: each point (N, 2) lies in at least one rectangle."""
    x, y = points[:, None, 0], points[:, None, 1]
    return np.any((x >= rects[:, 0] - tol) & (x <= rects[:, 2] + tol) & (y >= rects[:, 1] - tol)
                  & (y <= rects[:, 3] + tol), axis=1)


def test_there_is_traffic_and_it_drives(moving, track):
    pos, _, vel, _ = track
    assert pos.shape[1] >= 10
    dist = np.linalg.norm(np.diff(pos[..., :2], axis=0), axis=-1).sum(0)
    assert np.all(dist > 50.0)  # everyone gets somewhere in four minutes
    speed = np.linalg.norm(vel, axis=-1)
    assert speed.max() <= 14.0 + 1e-6 and np.median(speed) > 2.0


def test_vehicles_stay_on_the_asphalt(moving, track):
    """Footprints (corners and centre) on the road rectangles of the scene's road parts;
    corners may reach the sidewalk ring (also road class) in tight turns, and a truck's
    outer front corner, swinging wide in a left turn, can clip the far kerb corner by up
    to ~1 m where that block has no sidewalk (seen on 3 of 672k corner samples of one
    default map over 10 minutes; the rigid body follows its path tangent at its centre)."""
    pos, hd, _, size = track
    asphalt = road_rects(moving)
    paved = road_rects(moving, ("road_", "block_"))  # + sidewalks (road class)
    centre = pos[..., :2].reshape(-1, 2)
    assert inside_any(centre, asphalt).all()
    corners = footprint(pos, hd, np.broadcast_to(size, pos.shape)).reshape(-1, 2)
    on_asphalt = inside_any(corners, asphalt)
    assert on_asphalt.mean() > 0.995
    assert inside_any(corners[~on_asphalt], paved, tol=1.0).all()


def test_vehicles_never_overlap(moving):
    tr = moving.traffic
    st = tr.states(TIMES)
    boxes = footprint(st["position"], st["heading"], np.broadcast_to(tr.size, st["position"].shape))
    V = boxes.shape[1]
    for f in range(len(TIMES)):
        b = boxes[f]
        c = st["position"][f, :, :2]
        r = np.hypot(tr.size[:, 0], tr.size[:, 1]) / 2
        near = np.linalg.norm(c[:, None] - c[None], axis=-1) < r[:, None] + r[None]
        for i, j in zip(*np.nonzero(np.triu(near, 1))):
            if tr.moving[i] or tr.moving[j]:  # parked cars are placed as before (not our test)
                assert not overlap(b[i], b[j]), (TIMES[f], i, j)
    assert V > 10


def test_positions_continuous_in_time(moving, track):
    tr = moving.traffic
    t = np.sort(np.concatenate([TIMES[::8], TIMES[::8] + 1e-3]))
    st = tr.states(t)
    p, h = st["position"][:, tr.moving], st["heading"][:, tr.moving]
    dp = np.linalg.norm(p[1::2] - p[0::2], axis=-1)
    dh = np.abs(np.angle(np.exp(1j * (h[1::2] - h[0::2]))))
    assert dp.max() < 14.0 * 1e-3 * 1.5 + 1e-6  # no jumps: at most ~ v_max * dt
    assert dh.max() < 0.05
    # and velocity is the derivative of position (central differences within a step)
    mid = TIMES[::4] + 0.05
    h = 1e-4
    lo, hi, at = tr.states(mid - h), tr.states(mid + h), tr.states(mid)
    fd = (hi["position"] - lo["position"]) / (2 * h)
    err = np.linalg.norm(fd - at["velocity"], axis=-1)[:, tr.moving]
    assert np.percentile(err, 99) < 0.01 and err.max() < 0.5


def test_pose_is_a_pure_function_of_time():
    """A time asked alone (fresh scene) equals the same time asked after others."""
    t = np.array([97.3, 12.0])
    alone = scene_for("moving", size=200.0).traffic.states(t[:1])
    s2 = scene_for("moving", size=200.0)
    s2.traffic.states(np.arange(0, 150, 7.0))  # asks far beyond, out of order
    seq = s2.traffic.states(t)
    for k in alone:
        np.testing.assert_array_equal(alone[k][0], seq[k][0])


def test_modes_share_the_rest_of_the_scene():
    parked, none, moving = (scene_for(m, size=200.0) for m in ("parked", "none", "moving"))
    other = lambda s: {p.name: p for p in s.parts if not p.name.startswith("traffic_")}  # noqa: E731
    a, b, c = other(parked), other(none), other(moving)
    assert a.keys() == b.keys() == c.keys()
    for name in a:
        assert np.array_equal(a[name].vertices, b[name].vertices) and np.array_equal(a[name].vertices, c[name].vertices)
    assert not [p for p in none.parts if p.name.startswith("traffic_")]
    lane = {p.name for p in parked.parts if p.name.startswith("traffic_")}
    driving = {moving.parts[i].name for i in moving.traffic.moving_parts}
    assert driving and driving <= lane  # moving mode drops the ones that would overlap
    assert parked.traffic.moving.sum() == 0 and len(parked.moving_parts) == 0
    # parked cars (driveways, lots) stand still in every mode
    t = moving.traffic
    st = t.states([0.0, 30.0])
    still = ~t.moving
    assert still.any() and np.array_equal(st["position"][0, still], st["position"][1, still])


def test_instance_ids_stay_with_their_vehicle(moving):
    tr = moving.traffic
    ids = [moving.parts[i].instance_id for i in tr.part_index]
    assert list(tr.instance_id) == ids and len(set(ids)) == len(ids)
    m0, m1 = moving.merged(time=0.0), moving.merged(time=60.0)
    inst = np.asarray(m1.face_attributes["instance_id"])
    assert np.array_equal(inst, m0.face_attributes["instance_id"])
    assert not np.array_equal(m0.vertices, m1.vertices)


@pytest.mark.parametrize("value, message", [
    ("fast", "traffic: 'fast' is not a traffic mode; use one of moving, parked, none"),
    ({"mode": "moving", "speed_range": [14, 8]}, "traffic.speed_range: need 0 < low <= high"),
])
def test_bad_traffic_value_is_one_line_error(value, message):
    with pytest.raises(ConfigError) as e:
        from_dict(SceneConfig, {"traffic": value}, "scene.yaml")
    assert message in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("t", [0.0, 37.25, 151.0])
def test_table_box_is_the_posed_mesh_box(moving, t):
    """position / heading / size enclose each vehicle's mesh posed at ``t`` (merged's
    vertices), tightly: the mesh touches every face of the box."""
    tr = moving.traffic
    st = tr.states([t])
    verts = moving.part_vertices(t)
    for v, part in enumerate(tr.part_index):
        h = st["heading"][0, v]
        R = np.array([[np.cos(h), -np.sin(h), 0], [np.sin(h), np.cos(h), 0], [0, 0, 1]])
        local = (verts[part] - st["position"][0, v]) @ R  # into the box frame
        half = tr.size[v] / 2
        assert np.all(np.abs(local) <= half + 1e-6), (v, t)
        np.testing.assert_allclose(local.max(0), half, atol=1e-6)
        np.testing.assert_allclose(local.min(0), -half, atol=1e-6)
