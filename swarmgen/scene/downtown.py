"""The ``downtown`` generator: a seeded city centre of tall buildings and wide streets.

Layout: a grid of streets (``DowntownConfig.lanes_per_direction`` lanes each way,
double centre line, dashed lane lines, zebra crossings and stop lines at every
crossing) with jittered block sizes.  Every block is a raised slab whose rim is the
sidewalk (kerb height), lined with street trees, and holds either a plaza (paving,
lawn beds, tree rows) or one or two rows of lots, each a building or a surface
parking lot with parked cars.  Buildings are boxes, L shapes (a bar and a lower
wing) or stepped towers (podium, tower, crown), taller towards the map centre, with
panelled walls (one window swatch per storey pair, so windows keep their size on a
90 m facade), flat roofs with parapet slabs and rooftop units.  Moving traffic
drives every lane of the street grid (:func:`.roads.multilane_grid_graph`).

Ground-level surfaces sample one painted top-down texture by world (x, y), objects
sample the swatch atlas, and sun shadows are baked into the ground texture, as in
every district (:mod:`.builder`, :mod:`.props`).

Terrain (``terrain.relief > 0``, docs/terrain.md): the map is laid on the scene's height
field (:func:`.terrain.scene_terrain`, a jumped copy of the generator, so the plan is the
flat scene's): bare-ground tiles 15 cm below it, streets draped 3 cm above it, each
block's sidewalk a draped slab (a kerb rim and a frame ``sidewalk_width`` wide) with
its interior in tiles at the kerb, beds and parking lots draped on those, buildings on
level pads at the highest ground under their footprint with a foundation below the
lowest, trees bent onto the field, vehicles level at the height of their reference
point, moving traffic following the ground (``Traffic.ground``) and shadows baked onto
the field.  With relief 0 every surface is the flat original, byte for byte.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from ..config import SceneConfig
from . import shapes
from .builder import TILE, Builder, finish_scene, grid_blocks, grid_segments, lay_ground, pave, road_lines
from .model import Scene
from .props import add_tree, build_vehicle, draw_car, lane_traffic
from .roads import SETBACK, LaneSim, multilane_grid_graph
from .terrain import terrain_tiles
from .textures import GroundMap

# ground paint (RGB)
ASPHALT, WHITE, YELLOW = (64, 64, 68), (232, 232, 226), (226, 190, 60)
SIDEWALK, PAVING, PARKING, BARE = (182, 178, 170), (196, 188, 172), (80, 80, 84), (120, 114, 100)
GRASS = [(80, 124, 56), (92, 134, 60), (74, 112, 50)]
Z_ROAD = 0.03
BED_DZ = 0.02  # lawn beds and parking lots above the block slab
PANEL = 5.9  # largest wall panel side, metres (a swatch holds 6 m at TEXELS_PER_METRE)


#: where the first street lies in from the map edge, in blocks (:func:`.builder.road_lines`)
FIRST_STREET = (0.35, 0.7)


def street_lines(lo: float, hi: float, block: float, road: float, rng: np.random.Generator) -> np.ndarray:
    """Centre lines (sorted, metres) of parallel streets ``road`` wide covering [lo, hi],
    jittered blocks of ~``block`` (:func:`.builder.road_lines`, the first street
    :data:`FIRST_STREET` blocks in)."""
    return road_lines(lo, hi, block, road, rng, FIRST_STREET)


def panel_walls(length: float, width: float, z0: float, z1: float) -> trimesh.Trimesh:
    """The four side walls of the box ``[-length/2, length/2] x [-width/2, width/2] x
    [z0, z1]`` (metres), outward-facing, cut into panels of at most :data:`PANEL`
    metres a side (no top or bottom face)."""
    corners = np.array([(-length / 2, -width / 2), (length / 2, -width / 2), (length / 2, width / 2),
                        (-length / 2, width / 2)])
    zs = np.linspace(z0, z1, max(1, math.ceil((z1 - z0) / PANEL)) + 1)
    tris = []
    for i in range(4):  # counter-clockwise from above: outward normal to the right of each edge
        p, q = corners[i], corners[(i + 1) % 4]
        n_a = max(1, math.ceil(np.linalg.norm(q - p) / PANEL))
        t = np.linspace(0.0, 1.0, n_a + 1)
        a = p + t[:, None] * (q - p)  # (n_a + 1, 2)
        A0, A1 = np.repeat(a[:-1], len(zs) - 1, 0), np.repeat(a[1:], len(zs) - 1, 0)
        Z0, Z1 = np.tile(zs[:-1], n_a), np.tile(zs[1:], n_a)
        v0, v1 = np.column_stack([A0, Z0]), np.column_stack([A1, Z0])
        v2, v3 = np.column_stack([A1, Z1]), np.column_stack([A0, Z1])
        tris.append(np.stack([v0, v1, v2], 1))
        tris.append(np.stack([v0, v2, v3], 1))
    tri = np.concatenate(tris)
    return trimesh.Trimesh(tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3), process=False)


def _moved(mesh: trimesh.Trimesh, dx: float, dy: float) -> trimesh.Trimesh:
    mesh.apply_translation((dx, dy, 0.0))
    return mesh


def _block(length, width, z0, z1, cx, cy, wall_var, roof_var) -> list:
    """A panelled box from z0 to z1 centred at (cx, cy) with a parapet slab on top."""
    return [(_moved(panel_walls(length, width, z0, z1), cx, cy), "wall", wall_var),
            (shapes.slab(cx - length / 2 - 0.15, cy - width / 2 - 0.15, cx + length / 2 + 0.15,
                         cy + width / 2 + 0.15, z1, z1 + 0.5), "flatroof", roof_var)]


def _rooftop(rng, length, width, cx, cy, z, roof_var, tall: bool) -> list:
    """Rooftop units (and a lift core on tall buildings) on a roof of ``length`` x
    ``width`` centred at (cx, cy), standing on z (the parapet top)."""
    out = []
    if tall:
        cl, cw = min(length * 0.4, rng.uniform(5, 9)), min(width * 0.4, rng.uniform(4, 7))
        ox, oy = rng.uniform(-0.15, 0.15, 2) * (length, width)
        out.append((shapes.slab(cx + ox - cl / 2, cy + oy - cw / 2, cx + ox + cl / 2, cy + oy + cw / 2, z,
                                z + rng.uniform(3, 5)), "flatroof", roof_var + 1))
    for _ in range(int(rng.integers(1, 5))):
        s = np.minimum(rng.uniform(1.5, 4.5, 2), (length * 0.3, width * 0.3))
        c = rng.uniform(-0.32, 0.32, 2) * (length, width)
        out.append((shapes.slab(cx + c[0] - s[0] / 2, cy + c[1] - s[1] / 2, cx + c[0] + s[0] / 2,
                                cy + c[1] + s[1] / 2, z, z + rng.uniform(1.2, 2.8)), "flatroof", roof_var + 2))
    return out


def building(kind: str, length: float, width: float, height: float, rng) -> list:
    """Pieces of a ``box``, ``l_shape`` or ``stepped`` building whose footprint fits
    ``[-length/2, length/2] x [-width/2, width/2]`` (local frame, z up from 0, metres)."""
    wall, roof = int(rng.integers(10)), int(rng.integers(3))
    L, D, H = length - 0.4, width - 0.4, height  # room for the parapet's overhang
    tall = H > 30
    if kind == "l_shape":
        d1 = D * rng.uniform(0.4, 0.6)
        l2 = L * rng.uniform(0.3, 0.5)
        side = 1 if rng.uniform() < 0.5 else -1
        h2 = H * rng.uniform(0.45, 0.8)
        bar_cy = -D / 2 + d1 / 2
        wing_cx, wing_cy = side * (L / 2 - l2 / 2), -D / 2 + d1 + (D - d1) / 2
        pieces = _block(L, d1, 0.0, H, 0.0, bar_cy, wall, roof)
        pieces += _block(l2, D - d1, 0.0, h2, wing_cx, wing_cy, wall, roof)
        pieces += _rooftop(rng, L, d1, 0.0, bar_cy, H + 0.5, roof, tall)
        return pieces
    if kind == "stepped":
        h1 = min(H * 0.45, rng.uniform(6, 15))
        tl, tw = L * rng.uniform(0.5, 0.8), D * rng.uniform(0.5, 0.8)
        tx, ty = rng.uniform(-1, 1) * (L - tl) / 2, rng.uniform(-1, 1) * (D - tw) / 2
        pieces = _block(L, D, 0.0, h1, 0.0, 0.0, wall, roof)
        if H > 45 and rng.uniform() < 0.6:  # a narrower crown
            hm = h1 + (H - h1) * rng.uniform(0.55, 0.8)
            cl, cw = tl * rng.uniform(0.55, 0.8), tw * rng.uniform(0.55, 0.8)
            pieces += _block(tl, tw, h1, hm, tx, ty, wall, roof)
            pieces += _block(cl, cw, hm, H, tx, ty, wall, roof)
            pieces += _rooftop(rng, cl, cw, tx, ty, H + 0.5, roof, False)
        else:
            pieces += _block(tl, tw, h1, H, tx, ty, wall, roof)
            pieces += _rooftop(rng, tl, tw, tx, ty, H + 0.5, roof, tall)
        return pieces
    return _block(L, D, 0.0, H, 0.0, 0.0, wall, roof) + _rooftop(rng, L, D, 0.0, 0.0, H + 0.5, roof, tall)


def generate_downtown(cfg: SceneConfig, rng: np.random.Generator) -> Scene:
    """Build the downtown scene from ``cfg`` (``cfg.downtown``) using only ``rng``."""
    dc = cfg.downtown
    W, H = dc.size
    x_lo, y_lo, x_hi, y_hi = -W / 2, -H / 2, W / 2, H / 2
    rw, sw, n_lanes, lw = dc.road_width, dc.sidewalk_width, dc.lanes_per_direction, dc.lane_width
    # the height field draws from a jumped copy of rng (None when flat): the plan is the flat scene's
    b = Builder.for_map(cfg, (x_lo, y_lo, x_hi, y_hi), rng)
    ground = b.ground

    ground.fill_rect(x_lo, y_lo, x_hi, y_hi, BARE, rng, noise=0.2)
    lay_ground(b, (x_lo, y_lo, x_hi, y_hi), bare=True)

    xs = street_lines(x_lo, x_hi, dc.block[0], rw, rng)
    ys = street_lines(y_lo, y_hi, dc.block[1], rw, rng)
    street_grid(b, xs, ys, (x_lo, y_lo, x_hi, y_hi), dc, rng)

    # --- traffic in every lane of the grid (same draws whatever the traffic mode)
    graph = multilane_grid_graph(xs, ys, (x_lo, y_lo, x_hi, y_hi), lw, n_lanes)
    lane_traffic(b, graph, range(len(graph.lanes)), dc.cars_per_lane_km, rng, cfg.traffic.mode, Z_ROAD,
                 dc.truck_fraction)

    # --- blocks (a sliver at the map edge stays bare ground)
    r_centre = 0.5 * min(W, H)
    for blk in grid_blocks(xs, ys, (x_lo, y_lo, x_hi, y_hi), rw):
        if blk.x1 - blk.x0 >= 2 * sw + 4 and blk.y1 - blk.y0 >= 2 * sw + 4:
            city_block(b, blk.name, dc, rng, blk.x0, blk.y0, blk.x1, blk.y1, (0.0, 0.0), r_centre)

    return finish_scene(b, rng, lambda *a: LaneSim(graph, lw, n_lanes, *a))


def street_grid(b: Builder, xs, ys, bounds, dc, rng) -> list:
    """The street grid's surfaces (parts ``road_<k>``, 3 cm above the ground) and paint
    (asphalt, lane marks, zebra crossings): east-west streets at ``ys`` run the map's
    full width, north-south ones at ``xs`` stop at them; ``dc.road_width`` wide.
    Returns the segments [(x0, y0, x1, y1, axis)], metres."""
    rw = dc.road_width
    segments = grid_segments(xs, ys, bounds, rw)
    pave(b, segments, ASPHALT, 0.1, rng, Z_ROAD)
    _paint_marks(b.ground, segments, xs, ys, rw, dc.lane_width, dc.lanes_per_direction)
    return segments


def city_block(b: Builder, name, dc, rng, bx0, by0, bx1, by1, centre, r_centre) -> None:
    """One downtown block inside the streets [bx0, bx1] x [by0, by1]: its raised slab
    (sidewalk rim), a plaza or lots of buildings and parking, and street trees;
    buildings are taller the closer the block is to ``centre`` (x, y) (Gaussian of
    radius ``r_centre`` metres)."""
    sw, kerb = dc.sidewalk_width, dc.kerb_height
    b.ground.fill_rect(bx0, by0, bx1, by1, SIDEWALK, rng, noise=0.06)
    _block_slab(b, name, bx0, by0, bx1, by1, kerb, sw)
    ix0, iy0, ix1, iy1 = bx0 + sw, by0 + sw, bx1 - sw, by1 - sw
    centrality = math.exp(-(np.hypot((ix0 + ix1) / 2 - centre[0], (iy0 + iy1) / 2 - centre[1]) / r_centre) ** 2)
    u = rng.uniform()
    if u < dc.plaza_fraction:
        _plaza(b, name, rng, ix0, iy0, ix1, iy1, kerb)
    else:
        _lots(b, name, dc, rng, ix0, iy0, ix1, iy1, kerb, centrality)
    _street_trees(b, name, dc, rng, bx0, by0, bx1, by1, kerb)


# --------------------------------------------------------------------------- terrain


def _block_slab(b: Builder, name, x0, y0, x1, y1, kerb, sw) -> None:
    """A block's raised slab, class road: flat, one box (top fine ``sidewalk``, rim
    ``kerb``); on terrain a draped slab whose top is the sidewalk frame ``sw`` wide
    (``<name>_sidewalk``) and the interior in tiles at the kerb (``<name>_sidewalk_<c>_<r>``,
    fine ``sidewalk`` as the flat top; plazas are painted on them)."""
    if b.terrain is None:
        b.add_ground(f"{name}_sidewalk", "road", shapes.slab(x0, y0, x1, y1, 0.0, kerb), "sidewalk", side="kerb")
        return
    b.add_ground(f"{name}_sidewalk", "road", b.slab(x0, y0, x1, y1, 0.0, kerb, sw), "sidewalk", side="kerb")
    if 2 * sw < min(x1 - x0, y1 - y0):
        for (c, r), tile in terrain_tiles(b.terrain, x0 + sw, y0 + sw, x1 - sw, y1 - sw, kerb, b.cell, TILE):
            b.add_ground(f"{name}_sidewalk_{c}_{r}", "road", tile, "sidewalk")


def _paint_marks(ground: GroundMap, segments, xs, ys, rw, lw, n_lanes) -> None:
    """Double centre lines, dashed lane lines, zebra crossings and stop lines."""
    h = rw / 2
    zebra0, zebra1 = h + 1.0, h + 4.0  # zebra band, metres from a crossing's centre
    stop = h + SETBACK + 0.3  # stop line: just before the lanes end at the crossing's box
    for x0, y0, x1, y1, axis in segments:
        a0, a1 = (x0, x1) if axis == 0 else (y0, y1)
        c = (y0 + y1) / 2 if axis == 0 else (x0 + x1) / 2
        cross = xs if axis == 0 else ys

        def rect(s0, s1, t0, t1, color, axis=axis, c=c):  # this street's axis and centre
            if axis == 0:
                ground.fill_rect(s0, c + t0, s1, c + t1, color)
            else:
                ground.fill_rect(c + t0, s0, c + t1, s1, color)

        # free stretches between crossing zones
        cuts = sorted(float(q) for q in cross)
        stops = [a0] + [v for q in cuts for v in (q - stop - 1.0, q + stop + 1.0)] + [a1]
        for s0, s1 in zip(stops[::2], stops[1::2]):
            s0, s1 = max(s0, a0), min(s1, a1)
            if s1 - s0 < 1.0:
                continue
            for t in (-0.18, 0.18):  # double centre line
                rect(s0, s1, t - 0.06, t + 0.06, YELLOW)
            for k in range(1, n_lanes):
                for side in (-1, 1):
                    t = side * k * lw
                    for s in np.arange(s0, s1 - 3.0, 9.0):
                        rect(s, s + 3.0, t - 0.07, t + 0.07, WHITE)
        for q in cuts:  # zebra stripes across the whole carriageway, and stop lines
            for sgn in (-1, 1):
                b0, b1 = sorted((q + sgn * zebra0, q + sgn * zebra1))
                if b0 < a0 or b1 > a1:
                    continue
                for t in np.arange(-h + 0.6, h - 0.5, 1.2):
                    rect(b0, b1, t, t + 0.6, WHITE)
                # stop line on the incoming half (right-hand traffic: towards the crossing)
                s = q + sgn * stop
                half = (-h + 0.3, 0.0) if (sgn < 0) == (axis == 0) else (0.0, h - 0.3)
                rect(s - 0.2, s + 0.2, *half, WHITE)


def _street_trees(b: Builder, name, dc, rng, x0, y0, x1, y1, kerb) -> None:
    """Trees along the sidewalk ring, 1.3 m in from the kerb, every ``street_tree_spacing``
    metres (80 % of slots filled), kept clear of the corners."""
    inset = min(1.3, dc.sidewalk_width / 2)
    ring = [((x0, y0 + inset), (x1, y0 + inset)), ((x0, y1 - inset), (x1, y1 - inset)),
            ((x0 + inset, y0), (x0 + inset, y1)), ((x1 - inset, y0), (x1 - inset, y1))]
    k = 0
    for (ax, ay), (bx, by) in ring:
        length = np.hypot(bx - ax, by - ay)
        for s in np.arange(5.0, length - 4.9, dc.street_tree_spacing):
            if rng.uniform() < 0.8:
                f = s / length
                add_tree(b, f"{name}_street_tree_{k}", rng, ax + f * (bx - ax), ay + f * (by - ay), kerb, 0.7)
                k += 1


def _plaza(b: Builder, name, rng, x0, y0, x1, y1, kerb) -> None:
    """Paving with a joint grid, lawn beds and rows of trees (and the sidewalk slab under them)."""
    g = b.ground
    g.fill_rect(x0, y0, x1, y1, PAVING, rng, noise=0.05)
    step = rng.uniform(2.0, 4.0)
    for x in np.arange(x0 + step, x1, step):
        g.fill_rect(x - 0.05, y0, x + 0.05, y1, (170, 162, 150))
    for y in np.arange(y0 + step, y1, step):
        g.fill_rect(x0, y - 0.05, x1, y + 0.05, (170, 162, 150))
    w, h = x1 - x0, y1 - y0
    nbx, nby = (2, 1) if w >= h else (1, 2)
    bed = 0
    for i in range(nbx):
        for j in range(nby):
            cx0, cx1 = x0 + i * w / nbx, x0 + (i + 1) * w / nbx
            cy0, cy1 = y0 + j * h / nby, y0 + (j + 1) * h / nby
            mx, my = (cx1 - cx0) * rng.uniform(0.2, 0.3), (cy1 - cy0) * rng.uniform(0.2, 0.3)
            g.fill_rect(cx0 + mx, cy0 + my, cx1 - mx, cy1 - my, GRASS[int(rng.integers(len(GRASS)))], rng,
                        noise=0.15)
            b.add_ground(f"{name}_bed_{bed}", "vegetation",
                         b.quad(cx0 + mx, cy0 + my, cx1 - mx, cy1 - my, kerb + BED_DZ), "lawn")
            bed += 1
    k = 0
    spacing = rng.uniform(7.0, 10.0)
    for x in np.arange(x0 + 3.0, x1 - 2.9, spacing):  # tree rows along the plaza's long edges
        for y in (y0 + 2.5, y1 - 2.5):
            if w >= h:
                add_tree(b, f"{name}_tree_{k}", rng, x, y, kerb, 0.8)
                k += 1
    for y in np.arange(y0 + 3.0, y1 - 2.9, spacing):
        for x in (x0 + 2.5, x1 - 2.5):
            if w < h:
                add_tree(b, f"{name}_tree_{k}", rng, x, y, kerb, 0.8)
                k += 1


def _lots(b: Builder, name, dc, rng, x0, y0, x1, y1, kerb, centrality: float) -> None:
    """One or two rows of lots along the block's long axis: buildings and parking lots."""
    w, h = x1 - x0, y1 - y0
    along_x = w >= h
    length, depth = (w, h) if along_x else (h, w)
    rows = 2 if depth >= 2 * dc.building_width[0] + 2 else 1
    lo, hi = dc.building_width
    k = 0
    for r in range(rows):
        d0, d1 = r * depth / rows, (r + 1) * depth / rows
        edges = [0.0]
        while edges[-1] < length:
            edges.append(edges[-1] + rng.uniform(lo, hi))
        edges[-1] = length
        if len(edges) > 2 and edges[-1] - edges[-2] < lo * 0.7:
            edges.pop(-2)
        for a0, a1 in zip(edges[:-1], edges[1:]):
            if along_x:
                lx0, ly0, lx1, ly1 = x0 + a0, y0 + d0, x0 + a1, y0 + d1
            else:
                lx0, ly0, lx1, ly1 = x0 + d0, y0 + a0, x0 + d1, y0 + a1
            lname = f"{name}_lot_{k}"
            k += 1
            if rng.uniform() < dc.parking_lot_fraction:
                _parking(b, lname, rng, lx0, ly0, lx1, ly1, kerb)
                continue
            m = rng.uniform(0.6, 2.5, 4)  # margins: west, south, east, north
            bx0, by0, bx1, by1 = lx0 + m[0], ly0 + m[1], lx1 - m[2], ly1 - m[3]
            if bx1 - bx0 < 5 or by1 - by0 < 5:
                continue
            u = rng.uniform()
            kind = ("stepped" if u < dc.stepped_fraction else
                    "l_shape" if u < dc.stepped_fraction + dc.l_shape_fraction else "box")
            hlo, hhi = dc.building_height
            height = hlo + (hhi - hlo) * rng.uniform(0.05, 1.0) * (0.25 + 0.75 * centrality)
            heading = 0.0 if rng.uniform() < 0.5 else np.pi  # footprint axes stay on the lot's
            pieces = building(kind, bx1 - bx0, by1 - by0, height, rng)
            b.add_object(f"{lname}_{kind}", "building", b.pad(pieces, (bx0 + bx1) / 2, (by0 + by1) / 2, heading, kerb))


def _parking(b: Builder, name, rng, x0, y0, x1, y1, kerb) -> None:
    """A surface parking lot: asphalt, two rows of stalls facing a middle aisle, cars in ~55 %."""
    g = b.ground
    g.fill_rect(x0, y0, x1, y1, PARKING, rng, noise=0.1)
    b.add_ground(f"{name}_parking", "background", b.quad(x0, y0, x1, y1, kerb + BED_DZ), "parking")
    along_x = (x1 - x0) >= (y1 - y0)
    a0, a1 = (x0, x1) if along_x else (y0, y1)
    c0, c1 = (y0, y1) if along_x else (x0, x1)
    if c1 - c0 < 12:
        rows = [((c0 + c1) / 2, 0)]
    else:
        rows = [(c0 + 3.2, 0), (c1 - 3.2, 1)]
    k = 0
    for c, _ in rows:
        for s in np.arange(a0 + 2.0, a1 - 3.5, 2.8):
            if along_x:
                g.fill_rect(s - 0.05, c - 2.6, s + 0.05, c + 2.6, WHITE)
            else:
                g.fill_rect(c - 2.6, s - 0.05, c + 2.6, s + 0.05, WHITE)
            if rng.uniform() < 0.55:
                pieces = build_vehicle("car", draw_car(rng))
                hd = (np.pi / 2 if along_x else 0.0) + (np.pi if rng.uniform() < 0.5 else 0.0) + rng.normal(0, 0.03)
                x, y = (s + 1.4, c) if along_x else (c, s + 1.4)
                b.add_vehicle(f"{name}_parked_{k}", pieces, "car", x, y, hd, kerb + BED_DZ)
                k += 1


__all__ = ["FIRST_STREET", "building", "city_block", "generate_downtown", "panel_walls", "street_grid", "street_lines"]
