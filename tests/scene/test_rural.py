"""The ``rural`` generator: content (varied crop fields, farmsteads, woods, tree lines,
curved roads), ids and fine ids, ray-cast depth and ids against a MuJoCo render,
moving traffic on the curved roads (downward ray casts on the scene's own road
parts), no overlaps, lanes on the road surface,
determinism per seed, glTF round trip, config errors and the scene file.  Shared
checks live in test_downtown.py."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_downtown import (  # noqa: E402
    check_gltf,
    check_ids,
    check_modes_share_the_rest,
    check_no_overlap,
    check_render_against_ray_cast,
    check_traffic_on_road,
    digest,
    ground_under,
)

from swarmgen.config import ConfigError, SceneConfig, from_dict, load_yaml, rng_for
from swarmgen.config.scene import RuralConfig, fine_class_id
from swarmgen.flight import camera_rotation, world_from_camera
from swarmgen.scene import build_scene

ROOT = Path(__file__).resolve().parents[2]
CFG = SceneConfig(generator="rural", rural=RuralConfig(cars_per_road_km=16.0), traffic="moving")


@pytest.fixture(scope="module")
def scene():
    return build_scene(CFG, rng_for(0, "scene"))


def test_ids_and_fine_ids(scene):
    check_ids(scene, CFG)


def test_content(scene):
    names = [p.name for p in scene.parts]
    fields = [p for p in scene.parts if p.name.endswith("_field")]
    assert len(fields) >= 8 and all(int(np.unique(p.fine)[0]) == fine_class_id("field") for p in fields)
    assert sum(n.endswith("_barn") for n in names) >= 2 and sum(n.endswith("_house") for n in names) >= 2
    assert any("_shed_" in n for n in names)
    woods = {n.split("_tree_")[0] for n in names if "_tree_" in n and "_floor" not in n}
    per_wood = [sum(n.startswith(w + "_tree_") for n in names) for w in woods]
    assert max(per_wood) >= 40  # a dense stand
    assert any("_treeline_" in n for n in names)
    assert any(n.endswith("_yard") for n in names) and any(n.endswith("_pasture") for n in names)


def test_crop_fields_differ_in_colour_and_rows(scene):
    """Per field, from the painted ground texture: the mean colour, and the row period
    and direction (the strongest peak of the 2-D spectrum of a 32 m window)."""
    tex = scene.textures["ground"].astype(float)
    H, W, _ = tex.shape
    res = CFG.ground_texture_resolution
    x0, y0 = -CFG.rural.size[0] / 2, -CFG.rural.size[1] / 2
    means, periods, dirs = [], [], []
    for p in scene.parts:
        if not p.name.endswith("_field"):
            continue
        lo, hi = p.vertices.min(0), p.vertices.max(0)
        c = (lo + hi) / 2
        n = 128  # 32 m window at the field centre
        col = int((c[0] - x0) / res) - n // 2
        row = int((y0 + CFG.rural.size[1] - c[1]) / res) - n // 2
        if min(hi[:2] - lo[:2]) < 40 or col < 0 or row < 0 or col + n > W or row + n > H:
            continue
        win = tex[row:row + n, col:col + n].mean(-1)
        means.append(tex[row:row + n, col:col + n].reshape(-1, 3).mean(0))
        F = np.abs(np.fft.fftshift(np.fft.fft2(win - win.mean())))
        F[n // 2 - 2:n // 2 + 3, n // 2 - 2:n // 2 + 3] = 0  # drop the low-frequency noise
        r, q = np.unravel_index(F.argmax(), F.shape)
        fy, fx = (r - n // 2) / (n * res), (q - n // 2) / (n * res)  # cycles per metre
        periods.append(1.0 / np.hypot(fx, fy))
        dirs.append(abs(fx) > abs(fy))
    assert len(means) >= 5
    assert np.std(np.array(means), axis=0).max() > 15  # colours vary between fields
    periods = np.array(periods)
    rows = (periods > 0.5) & (periods < 3.3)  # rows 0.6-2.5 m apart (a window may hold a road)
    assert rows.mean() >= 0.7 and np.ptp(periods[rows]) > 0.5
    assert len(set(dirs)) == 2  # rows in both directions


def test_roads_are_curved_and_lanes_lie_on_them(scene):
    """The lanes contain arcs (corners, bends); every lane point lies on a road part."""
    g = scene.traffic.sim.graph
    arcs = [s for lane in g.lanes for s in lane.segments if s.kind == "arc"]
    assert len(arcs) >= 10 and min(s.radius for s in arcs) >= CFG.rural.corner_radius[0] - CFG.rural.road_width
    # lane points lie within the road surface: downward ray casts hit a road part (5 cm in
    # from the lane ends, which lie exactly on the seam between the loop's and the cross
    # road's strips, where a ray may pass between the two)
    pts = np.concatenate([lane.pose(np.linspace(0.05, lane.length - 0.05, 200))[0] for lane in g.lanes])
    under = ground_under(scene, pts)
    assert all(u >= 0 and scene.parts[u].name.startswith("road_") for u in under)


def test_depth_and_ids_against_ray_cast(gl_platform, scene):
    farm = [p for p in scene.parts if p.name.endswith("_barn")][0].vertices.mean(0)
    poses = [world_from_camera([farm[0] - 35, farm[1] - 35, 45.0], camera_rotation(45, -45, 0)),
             world_from_camera([0, 0, 70.0], camera_rotation(30, -70, 0)),
             world_from_camera([-100, 0, 50.0], camera_rotation(-30, -40, 0)),
             world_from_camera([0, -150, 60.0], camera_rotation(90, -55, 0))]
    check_render_against_ray_cast(scene, poses)


def test_moving_traffic_stays_on_the_road(scene):
    check_traffic_on_road(scene)


def test_vehicles_never_overlap(scene):
    check_no_overlap(scene)


def test_same_seed_same_scene_other_seed_other():
    cfg = replace(CFG, rural=RuralConfig(size=(300.0, 300.0)))
    a, b = build_scene(cfg, rng_for(5, "scene")), build_scene(cfg, rng_for(5, "scene"))
    assert digest(a) == digest(b) != digest(build_scene(cfg, rng_for(6, "scene")))


def test_traffic_modes_share_the_rest():
    check_modes_share_the_rest(replace(CFG, rural=RuralConfig(size=(300.0, 300.0))))


def test_gltf_round_trip(scene):
    check_gltf(scene)


def test_shadows_are_baked_on_the_ground(scene):
    alb, sh = scene.textures["ground"].astype(float), scene.shadowed_textures["ground"].astype(float)
    dark = sh.sum(-1) < 0.8 * alb.sum(-1)
    assert 0.01 < dark.mean() < 0.5 and np.all(sh <= alb + 1e-9)


def test_scene_file_is_the_default():
    assert load_yaml(SceneConfig, ROOT / "scenes" / "rural.yaml") == SceneConfig(generator="rural")


@pytest.mark.parametrize("bad, message", [
    ({"size": [100, 100]}, "rural.size"),
    ({"corner_radius": [5, 20]}, "rural.corner_radius"),
    ({"field_size": [80, 40]}, "rural.field_size"),
    ({"farmsteads": [3, 40]}, "rural.farmsteads"),
    ({"tree_line_probability": -0.1}, "rural.tree_line_probability"),
])
def test_bad_config_is_a_one_line_error(bad, message):
    with pytest.raises(ConfigError) as e:
        from_dict(SceneConfig, {"generator": "rural", "rural": bad}, "scene")
    assert message in str(e.value) and "\n" not in str(e.value)


def test_lanes_are_the_centre_lines_offset_by_a_quarter_width():
    """Every lane point lies road_width / 4 from its road's centre line (densely sampled,
    nearest point), on its right-hand side, and lanes are continuous (no jump between
    consecutive segments)."""
    from swarmgen.scene.roads import path_graph
    from swarmgen.scene.rural import road_network

    rc = CFG.rural
    nodes, roads = road_network(rc, np.random.default_rng(11))
    g = path_graph(nodes, roads, rc.road_width)
    for k, (_, _, path) in enumerate(roads):
        centre, hd = path.sample(0.02)
        for lane in g.lanes[2 * k:2 * k + 2]:
            u = np.linspace(0.0, lane.length, 400)
            pts, lhd, _ = lane.pose(u)
            d2 = ((pts[:, None] - centre[None]) ** 2).sum(-1)
            j = d2.argmin(1)
            np.testing.assert_allclose(np.sqrt(d2[np.arange(len(u)), j]), rc.road_width / 4, atol=2e-3)
            t = np.stack([np.cos(lhd), np.sin(lhd)], 1)
            rel = pts - centre[j]
            assert np.all(t[:, 0] * rel[:, 1] - t[:, 1] * rel[:, 0] < 0)  # right of the direction of travel
            assert np.max(np.linalg.norm(np.diff(pts, axis=0), axis=1)) < lane.length / 399 + 1e-6
