"""A district is one file of public names: a toy generator written here from
scene/builder.py, scene/props.py and the road graph alone (registered with
``register`` while they run) builds a scene whose layout, ids and vehicle table check out against
computations made here from the parts' own vertices."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from swarmgen.config import NeighborhoodConfig, SceneConfig, rng_for
from swarmgen.config.traffic import VEHICLE_KINDS
from swarmgen.scene import GENERATORS, build_scene, generator, names, register
from swarmgen.scene.builder import Builder, finish_scene, grid_blocks, grid_segments, lay_ground, pave, road_lines
from swarmgen.scene.lanes import build_road_graph
from swarmgen.scene.props import add_tree, lane_traffic, park_vehicle
from swarmgen.scene.textures import Atlas, GroundMap
from swarmgen.scene.traffic import TrafficSim

SIZE = 180.0
BOUNDS = (-SIZE / 2, -SIZE / 2, SIZE / 2, SIZE / 2)


def generate_toy(cfg: SceneConfig, rng: np.random.Generator):
    """Roads on a grid, a tree and a parked car per inner block, traffic in the lanes."""
    nb = cfg.neighborhood
    b = Builder(cfg, Atlas(), GroundMap(BOUNDS[0], BOUNDS[1], SIZE, SIZE, cfg.ground_texture_resolution))
    b.ground.fill_rect(*BOUNDS, (128, 118, 92), rng, noise=0.2)
    lay_ground(b, BOUNDS, bare=True)
    xs = road_lines(BOUNDS[0], BOUNDS[2], 50.0, nb.road_width, rng)
    ys = road_lines(BOUNDS[1], BOUNDS[3], 40.0, nb.road_width, rng)
    pave(b, grid_segments(xs, ys, BOUNDS, nb.road_width), (72, 72, 76), 0.1, rng, 0.03)
    graph = build_road_graph(xs, ys, BOUNDS, nb.road_width)
    lane_traffic(b, graph, range(len(graph.lanes)), 40.0, rng, cfg.traffic.mode, 0.03, 0.2)
    for blk in grid_blocks(xs, ys, BOUNDS, nb.road_width):
        if not blk.edge:
            cx, cy = (blk.x0 + blk.x1) / 2, (blk.y0 + blk.y1) / 2
            add_tree(b, f"{blk.name}_tree", rng, cx - 5.0, cy, 0.0)
            park_vehicle(b, f"{blk.name}_car", 0.0, rng, cx + 5.0, cy, 0.3, 0.0)
    return finish_scene(b, rng, functools.partial(TrafficSim, graph))


@pytest.fixture(scope="module", autouse=True)
def registered():
    """The toy generator registered as ``toy_grid`` while this module's tests run."""
    register("toy_grid")(generate_toy)
    yield
    GENERATORS.pop("toy_grid")


@pytest.fixture(scope="module", params=["parked", "moving"])
def toy(request, registered):
    cfg = SceneConfig(generator="toy_grid", neighborhood=NeighborhoodConfig(size=(SIZE, SIZE)),
                      traffic=request.param)
    return cfg, build_scene(cfg, rng_for(3, "scene"))


def test_registered_beside_the_built_ins():
    assert generator("toy_grid") is generate_toy
    assert {"neighborhood", "downtown", "rural", "mixed", "toy_grid"} <= set(names())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_blocks_and_roads_tile_the_map(seed):
    """Every point of the map lies in exactly one road rectangle or one block (sampled
    on a 0.5 m lattice of cell centres)."""
    rng = np.random.default_rng(seed)
    xs, ys = road_lines(BOUNDS[0], BOUNDS[2], 50.0, 9.0, rng), road_lines(BOUNDS[1], BOUNDS[3], 40.0, 9.0, rng)
    rects = [r[:4] for r in grid_segments(xs, ys, BOUNDS, 9.0)]
    blocks = grid_blocks(xs, ys, BOUNDS, 9.0)
    rects += [(k.x0, k.y0, k.x1, k.y1) for k in blocks]
    g = np.arange(BOUNDS[0] + 0.25, BOUNDS[2], 0.5)
    px, py = np.meshgrid(g, g)
    count = np.zeros(px.shape, int)
    for x0, y0, x1, y1 in rects:
        count += (px > x0) & (px < x1) & (py > y0) & (py < y1)
    assert (count == 1).all()
    assert len(blocks) == (len(xs) + 1) * (len(ys) + 1)
    edge = {(k.i, k.j) for k in blocks if k.edge}
    assert edge == {(i, j) for i in range(len(xs) + 1) for j in range(len(ys) + 1)
                    if i in (0, len(xs)) or j in (0, len(ys))}


def test_ids_and_classes(toy):
    cfg, scene = toy
    ids = [p.instance_id for p in scene.parts]
    assert sorted(ids) == list(range(1, len(ids) + 1))
    cls = {c.name: c.id for c in scene.classes}
    for p in scene.parts:
        assert len(p.fine) == len(p.faces)
        if p.name.endswith("_tree"):
            assert p.class_id == cls["vegetation"]
        if p.name.startswith("road_"):
            assert p.class_id == cls["road"]


def test_vehicle_table_matches_the_parts(toy):
    """Each vehicle's record against its part's vertices: class vehicle, and the
    vertices' box centre is the record's origin plus its local box centre turned by
    the heading (the pose the builder placed it at)."""
    cfg, scene = toy
    tr = scene.traffic
    cls = {c.name: c.id for c in scene.classes}
    assert tr is not None and len(tr.part_index) >= 5
    parked = [k for k, i in enumerate(tr.part_index) if scene.parts[i].name.endswith("_car")]
    assert len(parked) == sum(1 for p in scene.parts if p.name.endswith("_tree"))
    assert all(VEHICLE_KINDS[tr.kind[k]] == "car" for k in parked)  # truck fraction 0
    for k, i in enumerate(tr.part_index):
        part = scene.parts[i]
        assert part.class_id == cls["vehicle"] == tr.class_id[k] and part.instance_id == tr.instance_id[k]
        x, y, z, hd = tr.origin[k]
        c, s = np.cos(hd), np.sin(hd)
        local = part.vertices - (x, y, z)
        back = np.column_stack([c * local[:, 0] + s * local[:, 1], -s * local[:, 0] + c * local[:, 1],
                                local[:, 2]])
        lo, hi = back.min(0), back.max(0)
        np.testing.assert_allclose((lo + hi) / 2, tr.centre_local[k], atol=1e-6)
        np.testing.assert_allclose(hi - lo, tr.size[k], atol=1e-6)
    moving = tr.moving.sum()
    if cfg.traffic.mode == "moving":
        assert moving > 0 and tr.sim is not None and not tr.moving[parked].any()
    else:
        assert moving == 0 and tr.sim is None


def test_deterministic(toy):
    cfg, scene = toy
    again = build_scene(cfg, rng_for(3, "scene"))
    assert len(again.parts) == len(scene.parts)
    for p, q in zip(scene.parts, again.parts):
        assert p.name == q.name and np.array_equal(p.vertices, q.vertices) and np.array_equal(p.uv, q.uv)
