"""The ``mixed`` generator (a downtown beside a suburb, scene/mixed.py): both halves
built, one connected street network (every lane reachable from every other through
the crossings' exits), ids and fine ids, moving traffic over road parts (downward ray
casts), MuJoCo depth and ids against the independent ray cast, flat and on terrain,
determinism per seed, glTF round trip, build time."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
from test_district_terrain import scene_digest  # noqa: E402
from test_downtown import check_gltf, check_ids, check_render_against_ray_cast, check_traffic_on_road  # noqa: E402

from swarmgen.config import SceneConfig, rng_for
from swarmgen.config.scene import DowntownConfig, TerrainConfig
from swarmgen.flight import camera_rotation, world_from_camera
from swarmgen.scene import build_scene
from swarmgen.scene.registry import generator, names
from swarmgen.scene.terrain import scene_ground, scene_terrain

CFG = SceneConfig(generator="mixed", traffic="moving", downtown=DowntownConfig(size=(360.0, 300.0)))
HILLY = replace(CFG, terrain=TerrainConfig(relief=16.0, scale=90.0))


@pytest.fixture(scope="module", params=["flat", "hilly"])
def scene(request):
    cfg = CFG if request.param == "flat" else HILLY
    return cfg, build_scene(cfg, rng_for(1, "scene"))


def test_registered_and_listed():
    from swarmgen.config import ConfigError
    from swarmgen.scene import mixed

    with pytest.raises(ConfigError, match="mixed"):
        build_scene(SceneConfig(generator="uptown"), rng_for(0, "scene"))
    assert generator("mixed") is mixed.generate_mixed and "mixed" in names()


def test_ids_and_fine_ids(scene):
    check_ids(scene[1], scene[0])


def test_downtown_west_suburb_east(scene):
    """West of x = 0: downtown buildings (boxes, L shapes, stepped towers with flat
    roofs), some over 30 m; east: houses, lawns and driveways, all under 20 m."""
    cfg, s = scene
    bid = cfg.class_id("building")
    west = [p for p in s.parts if p.class_id == bid and p.vertices[:, 0].max() < 0]
    east = [p for p in s.parts if p.class_id == bid and p.vertices[:, 0].min() > 0]
    assert len(west) + len(east) == sum(p.class_id == bid for p in s.parts)  # none across the avenue
    assert len(west) >= 10 and len(east) >= 10
    assert all(p.name.endswith(("_box", "_l_shape", "_stepped")) for p in west)
    base = 0.0 if cfg.terrain.relief == 0 else 1.0 * cfg.terrain.relief  # pads stand on the hills
    assert max(np.ptp(p.vertices[:, 2]) for p in west) > 30.0
    assert all(np.ptp(p.vertices[:, 2]) < 25.0 + base for p in east)
    houses = [p for p in east if p.name.endswith("_house")]
    assert len(houses) >= 8
    names = [p.name for p in s.parts]
    for part in ("_lawn", "_driveway"):
        assert any(n.endswith(part) for n in names)
    for n in names:
        if n.endswith(("_lawn", "_driveway")):
            assert s.parts[names.index(n)].vertices[:, 0].min() > 0, n


def test_one_connected_street_network(scene):
    """Every crossing leads to every other one (the crossings joined by lanes form a
    strongly connected graph), with lanes on both sides of the avenue."""
    g = scene[1].traffic.sim.graph

    def strongly_connected(edges, nodes):
        def reach(e):
            start = min(nodes)
            seen, todo = {start}, [start]
            while todo:
                for j in e.get(todo.pop(), ()):
                    if j not in seen:
                        seen.add(j)
                        todo.append(j)
            return seen

        back: dict[int, set[int]] = {}
        for i, js in edges.items():
            for j in js:
                back.setdefault(j, set()).add(i)
        return reach(edges) == set(nodes) == reach(back)

    crossings: dict[int, set[int]] = {}
    for i, lane in enumerate(g.lanes):
        crossings.setdefault(int(g.lane_from[i]), set()).add(int(lane.node))
    assert strongly_connected(crossings, set(crossings) | {int(lane.node) for lane in g.lanes})
    mid = np.array([lane.pose(np.array([lane.length / 2]))[0][0] for lane in g.lanes])
    assert (mid[:, 0] < -20).sum() > 10 and (mid[:, 0] > 20).sum() > 10
    assert len(crossings) >= 6


def test_moving_traffic_stays_on_the_road(scene):
    check_traffic_on_road(scene[1], np.arange(0.0, 60.0, 1.0))


def test_depth_and_ids_match_a_ray_cast(gl_platform, scene):
    """Oblique views from over street crossings (downtown at 70 m looking across
    towers, one from 12 m over a crossing at the avenue, the suburb from 40 m) and one
    from 160 m straight down, above the ground under the camera."""
    cfg, s = scene
    g = scene_ground(s)
    nodes = s.traffic.sim.graph.node_centre
    poses = []
    for x, y, yaw, pitch, up in ((-90, -60, 45, -40, 70), (0, 30, 180, -10, 12), (60, -40, 30, -45, 40),
                                 (100, 60, 200, -60, 45), (0, 0, 0, -89, 160)):
        x, y = nodes[np.argmin(np.hypot(nodes[:, 0] - x, nodes[:, 1] - y))]  # over a crossing: in the open
        poses.append(world_from_camera([x, y, float(g.height(np.array([x, y]))) + up],
                                       camera_rotation(float(yaw), float(pitch), 0.0)))
    check_render_against_ray_cast(s, poses)


def test_terrain_under_the_mixed_map(scene):
    cfg, s = scene
    if cfg.terrain.relief == 0:
        assert s.bake.terrain is None
        return
    W, H = cfg.downtown.size
    t = scene_terrain(cfg.terrain, (-W / 2, -H / 2, W / 2, H / 2), rng_for(1, "scene"))
    road = np.concatenate([p.vertices for p in s.parts if p.name.startswith("road_")])
    assert np.abs(road[:, 2] - (t.height(road[:, :2]) + 0.03)).max() < 1e-9
    assert np.ptp(road[:, 2]) > 8.0


def test_deterministic_per_seed():
    cfg = replace(CFG, downtown=DowntownConfig(size=(240.0, 200.0)))
    a, b, c = (build_scene(cfg, rng_for(k, "scene")) for k in (5, 5, 6))
    assert scene_digest(a) == scene_digest(b) != scene_digest(c)


def test_gltf_round_trip(scene):
    check_gltf(scene[1])


def test_scene_file():
    from pathlib import Path

    from swarmgen.config import load_yaml

    cfg = load_yaml(SceneConfig, Path(__file__).resolve().parents[2] / "scenes" / "mixed.yaml")
    assert cfg == SceneConfig(generator="mixed", traffic="moving")


def test_build_time_at_the_default_map():
    for cfg in (SceneConfig(generator="mixed", traffic="moving"),
                SceneConfig(generator="mixed", traffic="moving", terrain=TerrainConfig(relief=24.0))):
        t0 = time.process_time()  # CPU seconds: the machine is shared
        build_scene(cfg, rng_for(0, "scene"))
        assert time.process_time() - t0 <= 10.0
