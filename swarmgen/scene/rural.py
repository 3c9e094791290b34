"""The ``rural`` generator: seeded farmland with curved roads, farmsteads and woods.

Roads (:mod:`.roads`): a loop with rounded corners (arcs of ``corner_radius``), a
bend in each of its east and west sides (three arcs of ``bend_radius``: out, back and
in again) and a cross road with an S-bend joining the loop's south and north sides
at two T-junctions.  Every road is a path of exact line and arc segments; its two
lanes are the same arcs offset by a quarter of the road width, driven by the
traffic simulation (:func:`.roads.path_graph`, :class:`.roads.LaneSim`), and its surface is a strip
of quads along the centre line sampled every metre or less (the chord of a 1 m
step on the tightest allowed lane arc lies within 1 cm of the arc).

Land: the map is cut (recursive guillotine splits) into parcels of ``field_size``;
each parcel is a crop field (rows of a random spacing, direction and pair of
colours), a pasture, a wood (a dense stand of trees in an ellipse on a dark
meadow), or a farmstead (a gravel yard with a house, a barn, sheds, a silo, trees
and a parked car or truck, the rest of the parcel pasture).  Tree lines run along
some parcel edges.  Objects keep clear of the roads.

Semantics: crop fields are ``field`` (coarse background, as the fields beyond every
map), pastures and the woods' floor ``lawn`` (vegetation), yards ``driveway``
(background); houses and barns have ``wall`` and ``roof`` faces, silos and shed roofs
``flat_roof``.

Terrain (``terrain.relief > 0``, docs/terrain.md): the land lies on the scene's height
field (:func:`.terrain.scene_terrain`, from a jumped copy of the generator: the plan is
the flat scene's of the same seed): parcels, pastures, woods' floors and yards draped
over it in tiles of at most 200 triangles (``<name>_<col>_<row>`` where a parcel needs
more than one), roads as strips 4 cm above it with a vertex row on the centre line,
cut into pieces of at most ``ROAD_PIECE`` metres (``road_<k>_<j>``), farm buildings on
level pads with foundations, trees bent onto the field, vehicles level at the height of
their reference point and the moving ones following the ground.  With relief 0 the
scene is the flat original, byte for byte.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import trimesh

from ..config import SceneConfig
from . import shapes
from .builder import Builder, finish_scene, ground_tiles, lay_ground
from .model import Scene
from .props import add_tree, lane_traffic, random_vehicle
from .roads import LaneSim, Path, path_graph
from .textures import GroundMap, value_noise

ASPHALT, WHITE, GRAVEL = (70, 70, 72), (226, 226, 220), (150, 140, 120)
#: crop colour pairs (crop, soil between the rows)
CROPS = [((176, 150, 72), (140, 112, 70)), ((96, 134, 52), (112, 92, 62)), ((200, 186, 70), (150, 128, 80)),
         ((120, 150, 60), (98, 80, 56)), ((150, 120, 84), (120, 94, 66)), ((84, 118, 48), (70, 92, 44)),
         ((212, 196, 92), (176, 160, 90)), ((136, 104, 72), (110, 84, 60))]
PASTURE = [(100, 140, 62), (112, 148, 70), (92, 128, 58)]
WOOD_FLOOR = (62, 88, 46)
Z_ROAD, Z_YARD = 0.04, 0.02
#: on terrain, a road's surface is cut into parts of at most this many metres of centre
#: line (4 triangles a metre: the per-pixel truths test a part's face planes)
ROAD_PIECE = 50.0


def _parcels(x0, y0, x1, y1, lo, hi, rng) -> list[tuple[float, float, float, float]]:
    """Guillotine split of a rectangle into parcels no side longer than ``hi`` (metres),
    cut at 35-65 % of the longer side; sides below ``2 lo`` are not cut further."""
    out, todo = [], [(x0, y0, x1, y1)]
    while todo:
        a0, b0, a1, b1 = todo.pop()
        w, h = a1 - a0, b1 - b0
        if max(w, h) <= hi or max(w, h) < 2 * lo:
            out.append((a0, b0, a1, b1))
            continue
        f = rng.uniform(0.35, 0.65)
        if w >= h:
            m = a0 + f * w
            todo += [(a0, b0, m, b1), (m, b0, a1, b1)]
        else:
            m = b0 + f * h
            todo += [(a0, b0, a1, m), (a0, m, a1, b1)]
    return sorted(out, key=lambda r: (r[1], r[0]))


def _bend(path: Path, radius: float, angle: float) -> Path:
    """A detour on a straight: turn by ``angle``, back by ``-2 angle``, and by ``angle``
    again (heading and line restored, advance ``4 radius sin|angle|``)."""
    return path.turn(radius, angle).turn(radius, -2 * angle).turn(radius, angle)


def road_network(rc, rng):
    """(nodes (2, 2), roads [(from, to, Path)]) of the rural map: the loop's two halves
    (east and west of the two T-junctions) and the cross road."""
    W, H = rc.size
    rw = rc.road_width
    L = rc.loop_inset
    x0, y0, x1, y1 = -W / 2 + L, -H / 2 + L, W / 2 - L, H / 2 - L
    margin = 2 * rw
    # corners no larger than leaves a straight of 2 margin + 30 m between them on every side
    r_max = max(2 * rw, (min(x1 - x0, y1 - y0) - 2 * margin - 30.0) / 2)
    r_sw, r_se, r_ne, r_nw = np.minimum(rng.uniform(*rc.corner_radius, 4), r_max)
    # T-junction x on the south and north sides, on their straights
    lo = max(x0 + r_sw, x0 + r_nw) + margin + 15.0
    hi = min(x1 - r_se, x1 - r_ne) - margin - 15.0
    xs = float(rng.uniform(lo, hi))
    span = y1 - y0
    shift = float(rng.uniform(-30, 30))
    xn = float(np.clip(xs + shift, lo, hi))
    d = xn - xs
    Rb = max(rc.bend_radius[0], abs(d) / 2 + 1.0)  # the cross road's S-bend: two arcs of Rb
    if abs(d) > 1e-6 and 2 * math.sqrt(Rb * abs(d) - d * d / 4) > span - 4 * margin - 10.0:
        xn, d = xs, 0.0  # no room for the S-bend and straights at both ends: a straight cross road
    nodes = np.array([(xs, y0), (xn, y1)])

    def side_with_bend(path: Path, side: float):
        """A straight of ``side`` metres with a bend of random radius and sign in it."""
        R = rng.uniform(*rc.bend_radius)
        ang = math.radians(rng.uniform(12, 28))
        ang = min(ang, math.asin(min(1.0, max(0.0, side - 2 * margin) / (4 * R))) * 0.95)
        adv = 4 * R * math.sin(ang)
        pre = (side - adv) * rng.uniform(0.3, 0.7)
        sign = 1 if rng.uniform() < 0.5 else -1
        return _bend(path.straight(pre), R, sign * ang).straight(side - adv - pre)

    east = Path((xs, y0), 0.0).straight(x1 - r_se - xs).turn(r_se, math.pi / 2)
    east = side_with_bend(east, (y1 - r_ne) - (y0 + r_se)).turn(r_ne, math.pi / 2).straight((x1 - r_ne) - xn)
    west = Path((xn, y1), math.pi).straight(xn - (x0 + r_nw)).turn(r_nw, math.pi / 2)
    west = side_with_bend(west, (y1 - r_nw) - (y0 + r_sw)).turn(r_sw, math.pi / 2).straight(xs - (x0 + r_sw))
    # cross road: north from the south junction, an S-bend shifting it by d = xn - xs
    cross = Path((xs, y0), math.pi / 2)
    if abs(d) > 1e-6:
        ang = math.acos(1 - abs(d) / (2 * Rb))
        adv = 2 * Rb * math.sin(ang)
        pre = 2 * margin + (span - adv - 4 * margin) * rng.uniform(0.3, 0.7)
        t = 1 if d < 0 else -1  # heading north, a left turn goes west
        cross.straight(pre).turn(Rb, t * ang).turn(Rb, -t * ang).straight(span - adv - pre)
    else:
        cross.straight(span)
    return nodes, [(0, 1, east), (1, 0, west), (0, 1, cross)]


class _RoadMask:
    """Distance queries against the roads' sampled centre lines."""

    def __init__(self, paths, half_width: float):
        self.pts = np.concatenate([p.sample(2.0)[0] for p in paths])
        self.half = half_width

    def clear_rect(self, x0, y0, x1, y1) -> bool:
        """Whether the rectangle keeps off every road surface (1 m margin)."""
        m = self.half + 1.0
        p = self.pts
        inside = (p[:, 0] > x0 - m) & (p[:, 0] < x1 + m) & (p[:, 1] > y0 - m) & (p[:, 1] < y1 + m)
        return not bool(inside.any())

    def clear(self, x, y, radius) -> bool:
        """Whether a disc of ``radius`` at (x, y) keeps off every road surface (1 m margin)."""
        d2 = np.min((self.pts[:, 0] - x) ** 2 + (self.pts[:, 1] - y) ** 2)
        return bool(d2 > (self.half + radius + 1.0) ** 2)


def _road_strip(path: Path, rw: float, z: float, skip: float = 0.0) -> tuple[trimesh.Trimesh, np.ndarray]:
    """(upward strip of quads ``rw`` wide along ``path`` at height z, (N, 2, 2) left/right
    edge points), without its first and last ``skip`` metres (those lie on straights)."""
    pts, hd = path.sample(1.0)
    if skip > 0:
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        total = arc[-1]
        keep = (arc > skip + 1e-6) & (arc < total - skip - 1e-6)
        p0 = np.array([np.interp(skip, arc, pts[:, 0]), np.interp(skip, arc, pts[:, 1])])
        p1 = np.array([np.interp(total - skip, arc, pts[:, 0]), np.interp(total - skip, arc, pts[:, 1])])
        pts = np.vstack([p0, pts[keep], p1])
        hd = np.concatenate([[hd[0]], hd[keep], [hd[-1]]])
    left = np.stack([-np.sin(hd), np.cos(hd)], 1) * rw / 2
    L, R = pts + left, pts - left
    n = len(pts)
    v = np.concatenate([np.column_stack([L, np.full(n, z)]), np.column_stack([R, np.full(n, z)])])
    i = np.arange(n - 1)
    faces = np.concatenate([np.stack([n + i, n + i + 1, i + 1], 1), np.stack([n + i, i + 1, i], 1)])
    mesh = trimesh.Trimesh(v[faces].reshape(-1, 3), np.arange(3 * len(faces)).reshape(-1, 3), process=False)
    return mesh, np.stack([L, R], 1)


def _draped_road(terrain, path: Path, rw: float, dz: float, skip: float = 0.0):
    """As :func:`_road_strip` on the height field: ([upward strips ``rw`` wide along ``path``,
    vertices ``dz`` above the field, three per cross-section (left edge, centre line,
    right edge), each strip at most :data:`ROAD_PIECE` metres of centre line], (N, 2, 2)
    left/right edge points) (metres, world)."""
    flat, edges = _road_strip(path, rw, 0.0, skip)
    L, R = edges[:, 0], edges[:, 1]
    C = (L + R) / 2
    n = len(C)
    xy = np.concatenate([L, C, R])
    v = np.column_stack([xy, terrain.height(xy) + dz])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(C, axis=0), axis=1))])
    cuts = np.unique(np.concatenate([[0], np.searchsorted(arc, np.arange(ROAD_PIECE, arc[-1], ROAD_PIECE)),
                                     [n - 1]]))
    pieces = []
    for a, c in zip(cuts[:-1], cuts[1:]):
        i = np.arange(a, c)
        # counter-clockwise from above: the left edge is on the left of the direction of travel
        quads = []
        for lo, hi in ((n, 0), (2 * n, n)):  # (centre, left) and (right, centre) rows
            quads.append(np.stack([lo + i, lo + i + 1, hi + i + 1], 1))
            quads.append(np.stack([lo + i, hi + i + 1, hi + i], 1))
        f = np.concatenate(quads)
        tri = v[f]
        pieces.append(trimesh.Trimesh(tri.reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3), process=False))
    return pieces, edges


def _polyline(ground: GroundMap, pts: np.ndarray, color, width_m: float) -> None:
    """Paint a polyline (N, 2) world metres ``width_m`` wide onto the ground map."""
    mask = np.zeros(ground.shape, np.uint8)
    px = np.round(ground.to_px(pts) * 16).astype(np.int32)
    cv2.polylines(mask, [px], False, 1, thickness=max(1, int(round(width_m / ground.res))), lineType=cv2.LINE_8,
                  shift=4)
    ground.img[mask.astype(bool)] = color


def generate_rural(cfg: SceneConfig, rng: np.random.Generator) -> Scene:
    """Build the rural scene from ``cfg`` (``cfg.rural``) using only ``rng``."""
    rc = cfg.rural
    W, H = rc.size
    x_lo, y_lo, x_hi, y_hi = -W / 2, -H / 2, W / 2, H / 2
    rw = rc.road_width
    # the height field draws from a jumped copy of rng (None when flat): the plan is the flat scene's
    b = Builder.for_map(cfg, (x_lo, y_lo, x_hi, y_hi), rng)
    ground = b.ground
    lay_ground(b, (x_lo, y_lo, x_hi, y_hi), bare=False)  # the parcels tile the whole map

    nodes, roads = road_network(rc, rng)
    mask = _RoadMask([p for _, _, p in roads], rw / 2)

    # --- land: parcels tiling the map at z = 0 (roads lie above them)
    parcels = _parcels(x_lo, y_lo, x_hi, y_hi, *rc.field_size, rng)
    n_farm = int(rng.integers(rc.farmsteads[0], rc.farmsteads[1] + 1))
    n_wood = int(rng.integers(rc.woods[0], rc.woods[1] + 1))
    kind = ["field"] * len(parcels)
    yards: dict[int, tuple] = {}
    for i in rng.permutation(len(parcels)):  # farmsteads where a yard fits clear of the roads
        if len(yards) == n_farm:
            break
        spot = _yard_spot(rng, mask, *parcels[i])
        if spot is not None:
            kind[i], yards[int(i)] = "farm", spot
    rest = [i for i in rng.permutation(len(parcels)) if kind[i] == "field"]
    for i in rest[:n_wood]:
        kind[i] = "wood"
    for i, (px0, py0, px1, py1) in enumerate(parcels):
        name = f"parcel_{i}"
        if kind[i] == "field" and rng.uniform() < 0.2:
            kind[i] = "pasture"
        if kind[i] == "field":
            _crop(b, name, rng, px0, py0, px1, py1)
        elif kind[i] == "pasture":
            _pasture(b, name, rng, px0, py0, px1, py1)
        elif kind[i] == "wood":
            _wood(b, name, rc, rng, mask, px0, py0, px1, py1)
        else:
            _farmstead(b, name, rc, rng, mask, px0, py0, px1, py1, yards[i])
    # tree lines along some parcel edges (each inner edge once: the parcel's east and north sides)
    for i, (px0, py0, px1, py1) in enumerate(parcels):
        for side, (a, c) in enumerate((((px1, py0), (px1, py1)), ((px0, py1), (px1, py1)))):
            if (side == 0 and px1 >= x_hi - 1) or (side == 1 and py1 >= y_hi - 1):
                continue
            if rng.uniform() < rc.tree_line_probability:
                _tree_line(b, f"parcel_{i}_treeline_{side}", rng, mask, np.array(a), np.array(c))

    # --- roads: painted asphalt with edge lines and a dashed centre line, strips above the land
    for k, (_, _, path) in enumerate(roads):
        skip = rw / 2 if k == 2 else 0.0  # the cross road starts at the loop's edge (no overlap)
        strip, edges = _road_strip(path, rw, Z_ROAD, skip) if b.terrain is None else \
            _draped_road(b.terrain, path, rw, Z_ROAD, skip)
        pts = path.sample(1.0)[0]
        _polyline(ground, pts, ASPHALT, rw + 0.1)
        for e in (0, 1):
            _polyline(ground, edges[:, e] + (edges[:, 1 - e] - edges[:, e]) * (0.35 / rw), WHITE, 0.15)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        dash = (arc % 9.0) < 3.0
        for run in np.split(np.arange(len(pts)), np.flatnonzero(np.diff(dash.astype(int))) + 1):
            if dash[run[0]] and len(run) > 1:
                _polyline(ground, pts[run], WHITE, 0.12)
        if b.terrain is None:
            b.add_ground(f"road_{k}", "road", strip, "road")
        else:
            for j, piece in enumerate(strip):
                b.add_ground(f"road_{k}_{j}", "road", piece, "road")
    # noise over the asphalt
    road_px = np.all(np.abs(ground.img - np.array(ASPHALT, np.float32)) < 0.5, axis=-1)
    n = value_noise(ground.shape, rng, octaves=(8, 32, 128))
    ground.img[road_px] *= (1 + 0.1 * n[road_px])[:, None]

    # --- traffic on both lanes of every road (same draws in every traffic mode)
    graph = path_graph(nodes, roads, rw)
    lane_traffic(b, graph, range(len(graph.lanes)), rc.cars_per_road_km / 2, rng, cfg.traffic.mode, Z_ROAD,
                 rc.truck_fraction)
    return finish_scene(b, rng, lambda *a: LaneSim(graph, rw / 2, 1, *a))


def _crop(b: Builder, name, rng, x0, y0, x1, y1) -> None:
    """A crop field: rows of random spacing (0.6-2.5 m) and direction in one of
    :data:`CROPS` colour pairs, a little value noise; fine class ``field``."""
    crop, soil = (np.array(c, np.float32) for c in CROPS[int(rng.integers(len(CROPS)))])
    spacing = rng.uniform(0.6, 2.5)
    duty = rng.uniform(0.35, 0.7)
    theta = rng.choice([0.0, np.pi / 2]) + rng.normal(0, 0.05)
    g = b.ground
    c0, r0 = np.floor(g.to_px(np.array([x0, y1]))).astype(int)
    c1, r1 = np.ceil(g.to_px(np.array([x1, y0]))).astype(int)
    c0, r0 = max(c0, 0), max(r0, 0)
    c1, r1 = min(c1, g.shape[1]), min(r1, g.shape[0])
    cols, rows = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
    x = g.x0 + cols * g.res
    y = g.y0 + g.height - rows * g.res
    phase = ((x * math.cos(theta) + y * math.sin(theta)) / spacing) % 1.0
    row = (phase < duty)[..., None]
    noise = value_noise(x.shape, rng, octaves=(3, 12, 48))[..., None]
    tint = rng.uniform(0.9, 1.1)
    g.img[r0:r1, c0:c1] = np.where(row, crop * tint, soil) * (1 + 0.12 * noise)
    ground_tiles(b, f"{name}_field", "background", x0, y0, x1, y1, 0.0, "field")


def _pasture(b: Builder, name, rng, x0, y0, x1, y1) -> None:
    b.ground.fill_rect(x0, y0, x1, y1, PASTURE[int(rng.integers(len(PASTURE)))], rng, noise=0.2)
    ground_tiles(b, f"{name}_pasture", "vegetation", x0, y0, x1, y1, 0.0, "lawn")


def _wood(b: Builder, name, rc, rng, mask, x0, y0, x1, y1) -> None:
    """A dark meadow with a dense stand of trees in an ellipse of ``wood_radius``."""
    b.ground.fill_rect(x0, y0, x1, y1, WOOD_FLOOR, rng, noise=0.25)
    ground_tiles(b, f"{name}_floor", "vegetation", x0, y0, x1, y1, 0.0, "lawn")
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    ra = min(rng.uniform(*rc.wood_radius), (x1 - x0) / 2 - 2)
    rb = min(rng.uniform(*rc.wood_radius), (y1 - y0) / 2 - 2)
    if ra < 4 or rb < 4:
        return
    n = min(300, int(math.pi * ra * rb / 45.0))
    k = 0
    for _ in range(n):
        t, r = rng.uniform(0, 2 * math.pi), math.sqrt(rng.uniform())
        x, y = cx + ra * r * math.cos(t), cy + rb * r * math.sin(t)
        if mask.clear(x, y, 3.0):
            add_tree(b, f"{name}_tree_{k}", rng, x, y, 0.0, 1.2)
            k += 1


def _tree_line(b: Builder, name, rng, mask, a: np.ndarray, c: np.ndarray) -> None:
    length = float(np.linalg.norm(c - a))
    k = 0
    for s in np.arange(rng.uniform(2, 6), length - 2, rng.uniform(5.0, 8.0)):
        p = a + (c - a) * (s / length) + rng.normal(0, 0.4, 2)
        if mask.clear(p[0], p[1], 3.0):
            add_tree(b, f"{name}_{k}", rng, p[0], p[1], 0.0, 1.0)
            k += 1


def _silo(radius: float, height: float, var: int) -> list:
    body = trimesh.creation.cylinder(radius=radius, height=height, sections=12)
    body.apply_translation((0, 0, height / 2))
    cap = trimesh.creation.cone(radius=radius * 1.05, height=radius * 0.8, sections=12)
    cap.apply_translation((0, 0, height))
    return [(body, "flatroof", var), (cap, "flatroof", var + 1)]


def _yard_spot(rng, mask, x0, y0, x1, y1):
    """(x0, y0, x1, y1) of a farmyard (at least 30 m a side, 3 m in from the parcel's edges)
    clear of the roads, or None when none of 20 tries fits."""
    w, h = x1 - x0, y1 - y0
    yw, yh = min(w - 6, rng.uniform(38, 60)), min(h - 6, rng.uniform(34, 52))
    if yw < 30 or yh < 30:
        return None
    for _ in range(20):
        ax = rng.uniform(x0 + 3, x1 - 3 - yw)
        ay = rng.uniform(y0 + 3, y1 - 3 - yh)
        if mask.clear_rect(ax, ay, ax + yw, ay + yh):
            return ax, ay, ax + yw, ay + yh
    return None


def _farmstead(b: Builder, name, rc, rng, mask, x0, y0, x1, y1, yard) -> None:
    """A yard with a house, a barn, one or two sheds, maybe a silo, trees and a vehicle;
    the parcel around the yard is pasture (four strips, no overlap)."""
    ax, ay, bx, by = yard
    yw, yh = bx - ax, by - ay
    cx, cy = (ax + bx) / 2, (ay + by) / 2
    bx0, by0, bx1, by1 = ax, ay, ax + yw, ay + yh
    col = PASTURE[int(rng.integers(len(PASTURE)))]
    for k, (a0, b0, a1, b1) in enumerate(((x0, y0, bx0, y1), (bx1, y0, x1, y1), (bx0, y0, bx1, by0),
                                          (bx0, by1, bx1, y1))):
        if a1 - a0 > 0.01 and b1 - b0 > 0.01:
            b.ground.fill_rect(a0, b0, a1, b1, col, rng, noise=0.2)
            ground_tiles(b, f"{name}_pasture_{k}", "vegetation", a0, b0, a1, b1, 0.0, "lawn")
    b.ground.fill_rect(bx0, by0, bx1, by1, GRAVEL, rng, noise=0.15)
    ground_tiles(b, f"{name}_yard", "background", bx0, by0, bx1, by1, 0.0, "driveway")
    heading = rng.choice([0.0, np.pi / 2, np.pi, -np.pi / 2])
    ca, sa = math.cos(heading), math.sin(heading)

    def at(u, v):  # yard-local (u along yw-ish, v) -> world, with the yard's rotation about its centre
        return cx + u * ca - v * sa, cy + u * sa + v * ca

    # layout in a yard-local square [-half, half]^2 (u, v): the barn fills the u > 0 half,
    # the house the (-, -) quadrant, sheds the (-, +) quadrant, a vehicle in the lane between
    half = min(yw, yh) / 2
    q = half - 3.0  # room in a quadrant
    hl, hd = rng.uniform(0.7, 1.0) * min(q, 13.0), rng.uniform(0.6, 0.9) * min(q, 9.0)
    hx, hy = at(-half / 2 - 0.75, -half / 2 - 0.75)
    b.add_object(f"{name}_house", "building",
                 b.pad(shapes.house(hl, hd, rng.uniform(3.5, 6), rng.uniform(2.5, 4),
                                    "gable" if rng.uniform() < 0.7 else "hip", int(rng.integers(10)),
                                    int(rng.integers(6))), hx, hy, heading + np.pi / 2, 0.0))
    bl, bd = rng.uniform(0.6, 1.0) * min(2 * half - 4, 34.0), rng.uniform(0.6, 1.0) * min(q, 16.0)
    bxc, byc = at(half / 2 + 0.75, 0.0)
    b.add_object(f"{name}_barn", "building",
                 b.pad(shapes.house(bl, bd, rng.uniform(4.5, 7), rng.uniform(3.5, 6), "gable",
                                    int(rng.choice([4, 5, 8, 6])), int(rng.integers(6)), overhang=0.6),
                       bxc, byc, heading + np.pi / 2, 0.0))
    n_sheds = int(rng.integers(1, 3))
    for k in range(n_sheds):
        sl, sd = rng.uniform(0.6, 0.95) * min(q, 10.0), rng.uniform(0.6, 0.95) * min(q / n_sheds, 7.0)
        sx, sy = at(-half / 2 - 0.75, 1.5 + (k + 0.5) * (half - 1.5) / n_sheds)
        b.add_object(f"{name}_shed_{k}", "building",
                     b.pad(shapes.garage(sl, sd, rng.uniform(2.5, 4), int(rng.integers(10))), sx, sy,
                           heading, 0.0))
    r = rng.uniform(2.0, 3.5)
    if bl / 2 + 2 * r + 2 < half:  # a silo beyond the barn's end
        sx, sy = at(half / 2 + 0.75, half - r - 1)
        b.add_object(f"{name}_silo", "building", b.pad(_silo(r, rng.uniform(8, 14), int(rng.integers(2))),
                                                       sx, sy, 0.0, 0.0))
    pieces, vkind = random_vehicle(rc.truck_fraction, rng)
    vx, vy = at(0.0, rng.uniform(-1, 1) * max(0.0, half - 6.0))
    b.add_vehicle(f"{name}_{vkind}", pieces, vkind, vx, vy, heading + np.pi / 2 + rng.normal(0, 0.03), 0.0)
    k = 0
    for _ in range(int(rng.integers(2, 6))):  # yard trees outside the yard, on its rim
        t = rng.uniform(0, 2 * math.pi)
        x, y = cx + (yw / 2 + 3) * math.cos(t), cy + (yh / 2 + 3) * math.sin(t)
        if x0 + 1 < x < x1 - 1 and y0 + 1 < y < y1 - 1 and mask.clear(x, y, 3.0):
            add_tree(b, f"{name}_tree_{k}", rng, x, y, 0.0, 1.1)
            k += 1


__all__ = ["generate_rural", "road_network"]
