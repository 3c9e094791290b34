"""The ``mixed`` generator: a downtown beside a suburb, on one street grid.

The map is ``DowntownConfig.size``.  Its west half (``x < 0``) is downtown, built by
the downtown's block code (:func:`.downtown.city_block`: plazas, lots of tall buildings
with flat roofs and rooftop units, surface parking, street trees; buildings tallest at
the half's centre, lowest towards the suburb); its east half is the neighbourhood's
suburb (:mod:`.suburb`'s residential lots, parks and commercial blocks with its
``NeighborhoodConfig`` parameters, outskirts along the map edge).  One connected grid of
the downtown's streets (``lanes_per_direction`` lanes each way, lane marks, zebra
crossings) serves both: east-west streets run the map's full width, north-south streets
follow the downtown's block spacing west of the boundary avenue at x = 0 and the
suburb's east of it.  Moving traffic drives every lane (:func:`.roads.multilane_grid_graph`,
:class:`.roads.LaneSim`), denser downtown (``cars_per_lane_km``) than in the suburb
(``NeighborhoodConfig.cars_per_road_km`` per street, shared among its lanes).

There is no ``mixed:`` config block: the halves take their parameters from ``downtown:``
and ``neighborhood:`` (the suburb's ``size``, ``block[1]``, ``road_width`` and
``streets`` are not used; the building-variety fields are).  Terrain (``terrain:``) and
building variety draw from jumped copies of the generator as in the neighbourhood.
"""

from __future__ import annotations

import numpy as np

from ..config import SceneConfig
from . import downtown as dt
from .builder import Builder, finish_scene, grid_blocks, lay_ground
from .model import Scene
from .props import lane_traffic
from .roads import LaneSim, multilane_grid_graph
from .suburb import suburb_block


def street_lines(x_lo: float, x_hi: float, dc, nb, rng) -> np.ndarray:
    """North-south street centre lines (sorted, metres): the downtown's jittered
    spacing from the west edge up to the boundary avenue at x = 0, the suburb's
    (``nb.block[0]``, jittered -20..+20 %) east of it, as the neighbourhood lays its
    roads: a street more while a block of 0.8 x ``nb.block[0]`` still fits, none
    beyond ``x_hi`` less half a street (what remains east is the outskirts)."""
    rw = dc.road_width
    west = dt.street_lines(x_lo, 0.0, dc.block[0], rw, rng)
    west = west[west <= -(rw + 0.6 * dc.block[0])]  # no sliver of a block beside the avenue
    east = [0.0]
    while east[-1] + rw + 0.8 * nb.block[0] < x_hi - rw / 2:
        east.append(east[-1] + rw + nb.block[0] * rng.uniform(0.8, 1.2))
    east = np.array(east)
    return np.concatenate([west, east[east <= x_hi - rw / 2]])


def generate_mixed(cfg: SceneConfig, rng: np.random.Generator) -> Scene:
    """Build the mixed scene from ``cfg`` (``cfg.downtown``, ``cfg.neighborhood``) using only ``rng``."""
    dc, nb = cfg.downtown, cfg.neighborhood
    W, H = dc.size
    bounds = x_lo, y_lo, x_hi, y_hi = -W / 2, -H / 2, W / 2, H / 2
    rw, n_lanes, lw = dc.road_width, dc.lanes_per_direction, dc.lane_width
    b = Builder.for_map(cfg, bounds, rng, variety=not nb.default_variety)

    b.ground.fill_rect(x_lo, y_lo, x_hi, y_hi, dt.BARE, rng, noise=0.2)
    lay_ground(b, bounds, bare=True)
    xs = street_lines(x_lo, x_hi, dc, nb, rng)
    ys = dt.street_lines(y_lo, y_hi, dc.block[1], rw, rng)
    dt.street_grid(b, xs, ys, bounds, dc, rng)

    # --- traffic in every lane (same draws whatever the traffic mode): downtown's density
    # on lanes west of the avenue, the suburb's per street east of it
    graph = multilane_grid_graph(xs, ys, bounds, lw, n_lanes)
    mid = [lane.pose(np.array([lane.length / 2]))[0][0] for lane in graph.lanes]
    west = [k for k, m in enumerate(mid) if m[0] < 0.0]
    east = [k for k, m in enumerate(mid) if m[0] >= 0.0]
    lane_traffic(b, graph, west, dc.cars_per_lane_km, rng, cfg.traffic.mode, dt.Z_ROAD, dc.truck_fraction)
    lane_traffic(b, graph, east, nb.cars_per_road_km / (2 * n_lanes), rng, cfg.traffic.mode, dt.Z_ROAD,
                 nb.truck_fraction)

    # --- blocks: downtown west of the avenue, suburb east of it
    centre, r_centre = (x_lo / 2, 0.0), 0.5 * min(W / 2, H)
    for blk in grid_blocks(xs, ys, bounds, rw):
        x0, y0, x1, y1 = blk.x0, blk.y0, blk.x1, blk.y1
        if x1 <= 0.0:
            if x1 - x0 >= 2 * dc.sidewalk_width + 4 and y1 - y0 >= 2 * dc.sidewalk_width + 4:
                dt.city_block(b, blk.name, dc, rng, x0, y0, x1, y1, centre, r_centre)
            continue
        suburb_block(b, blk.name, nb, rng, x0, y0, x1, y1, edge=blk.east or blk.south or blk.north)

    return finish_scene(b, rng, lambda *a: LaneSim(graph, lw, n_lanes, *a))


__all__ = ["generate_mixed", "street_lines"]
