"""The ``neighborhood`` generator: a seeded procedural suburb.

Layout: a grid of roads with jittered block sizes; every block is a suburb block
(:func:`.suburb.suburb_block`: a raised slab whose rim is the sidewalk, holding
residential lots, a park or a commercial lot, and street trees; outskirts at the map
edge).  Streets carry lane marks and moving traffic (cars and trucks in their lanes).
Beyond the road grid lie fields.

Ground-level surfaces (roads, sidewalks, lawns, driveways, parking, bare ground) all
sample one top-down painted texture by world (x, y) so lane marks and baked shadows
line up exactly with the geometry.  Objects sample a swatch atlas.

Opt-in (docs/terrain.md; the defaults build the paper's scene unchanged): a height
field under the map (``terrain:``, scene/terrain.py) that every surface, building pad,
tree and vehicle follows, and building variety (``NeighborhoodConfig.roof_styles``,
``garage_probability``, ``porch_probability``, ``varied_materials``).  Both draw from
jumped copies of the generator, so the layout is that of the plain scene of the seed.

Opt-in street network (``NeighborhoodConfig.streets: organic``, docs/districts.md): the
grid grown into curved streets, T-junctions and cul-de-sacs, laid by
:func:`.streets.organic_streets`.  The grid's code path and draws are untouched.
"""

from __future__ import annotations

import functools

import numpy as np

from ..config import SceneConfig
from .builder import Builder, finish_scene, grid_blocks, grid_segments, lay_ground, local_box, pave, road_lines
from .lanes import build_road_graph
from .model import Scene
from .props import random_vehicle
from .roads import LaneSim
from .streets import organic_streets
from .suburb import ASPHALT, BARE, LANE, Z_ROAD, suburb_block
from .traffic import IDM_S0, TrafficSim


def generate_neighborhood(cfg: SceneConfig, rng: np.random.Generator) -> Scene:
    """Build the neighbourhood scene from ``cfg`` using only ``rng`` for randomness."""
    nb = cfg.neighborhood
    W, H = nb.size
    bounds = x_lo, y_lo, x_hi, y_hi = -W / 2, -H / 2, W / 2, H / 2
    rw = nb.road_width
    # terrain and building variety draw from jumped copies of rng: rng's own stream,
    # hence the layout, is that of the flat, default-building scene of the same seed
    b = Builder.for_map(cfg, bounds, rng, variety=not nb.default_variety)
    ground = b.ground

    # bare ground over the whole map, fields beyond it (below, so the map wins)
    ground.fill_rect(x_lo, y_lo, x_hi, y_hi, BARE, rng, noise=0.25)
    lay_ground(b, bounds, bare=True)

    if nb.streets == "organic":  # curved streets, T-junctions and cul-de-sacs (docs/districts.md)
        graph = organic_streets(b, cfg, rng, bounds)
        return finish_scene(b, rng, lambda *a: LaneSim(graph, rw / 2, 1, *a))

    xs = road_lines(x_lo, x_hi, nb.block[0], rw, rng)
    ys = road_lines(y_lo, y_hi, nb.block[1], rw, rng)
    # --- roads: horizontal roads run the full width; vertical roads stop at them
    segments = grid_segments(xs, ys, bounds, rw)
    pave(b, segments, ASPHALT, 0.12, rng, Z_ROAD)
    for x0, y0, x1, y1, axis in segments:  # dashed centre lines, stopping short of crossings
        a0, a1 = (x0, x1) if axis == 0 else (y0, y1)
        c = (y0 + y1) / 2 if axis == 0 else (x0 + x1) / 2
        cross = xs if axis == 0 else ys
        for s in np.arange(a0 + 2.0, a1 - 3.0, 9.0):
            if np.any(np.abs(cross - (s + 1.5)) < rw / 2 + 3.0):
                continue
            if axis == 0:
                ground.fill_rect(s, c - 0.08, s + 3.0, c + 0.08, LANE)
            else:
                ground.fill_rect(c - 0.08, s, c + 0.08, s + 3.0, LANE)

    graph = build_road_graph(xs, ys, bounds, rw) if cfg.traffic.mode == "moving" else None
    _grid_traffic(b, segments, graph, rng)
    for blk in grid_blocks(xs, ys, bounds, rw):
        suburb_block(b, blk.name, nb, rng, blk.x0, blk.y0, blk.x1, blk.y1, blk.edge)
    return finish_scene(b, rng, functools.partial(TrafficSim, graph))


def _grid_traffic(b: Builder, segments, graph, rng: np.random.Generator) -> None:
    """Vehicles in the lanes of the road ``segments`` (every mode makes the same random
    draws, so the rest of the scene is the same; ``none`` adds no vehicle, ``moving``
    snaps vehicles onto the road ``graph``'s lanes and drops those that would overlap or
    stand in a crossing)."""
    nb, mode = b.cfg.neighborhood, b.cfg.traffic.mode
    rw = nb.road_width
    on_lane: dict[int, list[tuple[float, float]]] = {}  # lane -> (centre arc, length) placed
    for k, (x0, y0, x1, y1, axis) in enumerate(segments):
        length = (x1 - x0) if axis == 0 else (y1 - y0)
        n = rng.poisson(length * nb.cars_per_road_km / 1000.0)
        c = (y0 + y1) / 2 if axis == 0 else (x0 + x1) / 2
        last = {-1: -1e9, 1: -1e9}
        for s in np.sort(rng.uniform(3, max(3.0, length - 3), n)):
            lane = 1 if rng.uniform() < 0.5 else -1
            if s - last[lane] < 9.0:
                continue
            last[lane] = s
            offset = lane * rw / 4
            if axis == 0:
                px, py, heading = x0 + s, c - offset, 0.0 if lane > 0 else np.pi
            else:
                px, py, heading = c + offset, y0 + s, np.pi / 2 if lane > 0 else -np.pi / 2
            lane_heading = heading
            heading += rng.normal(0, 0.02)
            pieces, kind = random_vehicle(nb.truck_fraction, rng)
            if mode == "none":
                continue
            sim = None
            if mode == "moving":
                sim = _lane_slot(graph, on_lane, pieces, px, py, lane_heading)
                if sim is None:
                    continue
                (px, py), heading = graph.lanes[sim[0]].pose(np.array([sim[1]]))[0][0], lane_heading
            b.add_vehicle(f"traffic_{k}_{int(s)}", pieces, kind, px, py, heading, Z_ROAD, sim)


def _lane_slot(graph, on_lane, pieces, x, y, heading):
    """(lane, centre arc length) for a vehicle placed at (x, y) along ``heading`` if it
    fits wholly on a lane of ``graph`` clear of the vehicles already there, else None."""
    where = graph.locate(x, y, heading)
    if where is None:
        return None
    lane, s = where
    length = float(local_box(pieces)[0][0])
    if s - length / 2 < 0.5 or s + length / 2 > graph.lanes[lane].length - 0.5:
        return None
    for s2, l2 in on_lane.get(lane, []):
        if abs(s - s2) < (length + l2) / 2 + IDM_S0:
            return None
    on_lane.setdefault(lane, []).append((s, length))
    return lane, s


__all__ = ["generate_neighborhood"]
