"""The ``neighborhood`` generator: a seeded procedural suburb.

Layout: a grid of roads with jittered block sizes; every block is a raised slab
whose rim is the sidewalk (kerb height), filled with either residential lots
(lawn, house with gable or hip roof, driveway, parked car, garden trees, hedges),
a park (lawn and tree clusters) or a commercial lot (large flat-roofed buildings
over a parking area with parked cars).  Streets carry lane marks, street trees and
moving traffic (cars and trucks in their lanes).  Beyond the road grid lie fields.

Ground-level surfaces (roads, sidewalks, lawns, driveways, parking, bare ground) all
sample one top-down painted texture by world (x, y) so lane marks and baked shadows
line up exactly with the geometry.  Objects sample a swatch atlas.

Opt-in (docs/terrain.md; the defaults build the paper's scene unchanged): a height
field under the map (``terrain:``, scene/terrain.py) that every surface, building pad,
tree and vehicle follows, and building variety (``NeighborhoodConfig.roof_styles``,
``garage_probability``, ``porch_probability``, ``varied_materials``).  Both draw from
jumped copies of the generator, so the layout is that of the plain scene of the seed.
"""

from __future__ import annotations

import functools

import numpy as np

from ..config import SceneConfig
from ..config.scene import fine_class_id
from . import shapes
from .lighting import GroundBake, sun_direction
from .model import Part, Scene
from .registry import register
from .terrain import Terrain, draped_grid, draped_slab, scene_terrain, terrain_tiles
from .textures import VARIED, Atlas, GroundMap
from .traffic import IDM_S0, VEHICLE_KINDS, Traffic, TrafficSim, build_road_graph

# ground paint (RGB)
ASPHALT, LANE, SIDEWALK = (72, 72, 76), (235, 225, 180), (178, 176, 170)
DRIVEWAY, PARKING, BARE = (160, 156, 148), (84, 84, 88), (128, 118, 92)
GRASS = [(86, 128, 58), (98, 140, 62), (78, 118, 52), (106, 136, 70)]
FIELD = (112, 120, 74)

GROUND_Z = {"ground": 0.0, "road": 0.03}  # heights of ground-level layers above the slab
LAWN_DZ, DRIVE_DZ = 0.02, 0.04  # heights above the block slab (kerb)

#: fine class of an object piece by its material kind (shapes.py); vehicles name theirs
KIND_FINE = {"wall": "wall", "roof": "roof", "flatroof": "flat_roof", "trunk": "trunk",
             "foliage": "crown", "conifer": "crown", "hedge": "hedge", "field": "field",
             # building variety and terrain (docs/terrain.md)
             "wall_v": "wall", "roof_v": "roof", "flatroof_v": "flat_roof", "plinth": "wall", "post": "wall"}

#: how far a building's foundation reaches below the lowest ground under it, metres
FOUNDATION_DEPTH = 0.3
#: on terrain the bare-ground tiles lie this far below the field (metres) and
#: vegetation is sunk as far into it: every draped surface (roads 3 cm above the field)
#: interpolates the field linearly between its own vertices, 4 m apart, which departs
#: from the ground tiles' interpolation by up to curvature * cell^2 / 8 (~4 cm on
#: steep hills); the margin keeps the ground from poking through
TERRAIN_SINK = 0.15


def _road_lines(lo: float, hi: float, block: float, road: float, rng) -> np.ndarray:
    """Centre lines of parallel roads covering [lo, hi] with jittered block sizes."""
    lines = [lo + road / 2 + rng.uniform(0.3, 0.8) * block]
    while lines[-1] + road + 0.8 * block < hi - road / 2:
        lines.append(lines[-1] + road + block * rng.uniform(0.8, 1.2))
    lines = np.array(lines)
    return lines[lines <= hi - road / 2]  # a small map may hold no road at all


class _Builder:
    """Collects parts with instance ids and texture coordinates."""

    def __init__(self, cfg: SceneConfig, atlas: Atlas, ground: GroundMap, terrain: Terrain | None = None,
                 variety: np.random.Generator | None = None):
        self.cfg, self.atlas, self.ground = cfg, atlas, ground
        self.parts: list[Part] = []
        self.vehicles: list[dict] = []  # one record per vehicle part (see _add_vehicle)
        #: the height field (None: the flat map) and the building-variety generator
        #: (None: the paper's buildings); see docs/terrain.md
        self.terrain, self.variety = terrain, variety
        self.cell = cfg.terrain.cell

    # --- ground-level geometry: on the flat map exactly the original shapes, on
    # terrain the same rectangles draped over the field (heights relative to it)
    def quad(self, x0, y0, x1, y1, z):
        """Upward rectangle at height ``z`` above the ground (shapes.quad when flat)."""
        if self.terrain is None:
            return shapes.quad(x0, y0, x1, y1, z)
        return draped_grid(self.terrain, x0, y0, x1, y1, z, self.cell)

    def slab(self, x0, y0, x1, y1, z0, z1, ring=None):
        """Raised slab from ``z0`` to ``z1`` above the ground (shapes.slab when flat);
        on terrain its top only ``ring`` metres in from the rim when given (the lots
        cover the rest: a block's sidewalk stays a few hundred triangles)."""
        if self.terrain is None:
            return shapes.slab(x0, y0, x1, y1, z0, z1)
        return draped_slab(self.terrain, x0, y0, x1, y1, z0 - 0.3, z1, self.cell, ring)

    def z(self, x, y, dz) -> float:
        """Height ``dz`` above the ground at (x, y), world metres."""
        if self.terrain is None:
            return dz
        return float(self.terrain.height(np.array([x, y], float)) + dz)

    def follow(self, pieces):
        """Pieces placed at a height above the flat ground, bent onto the terrain
        (every vertex raised by the field at its x, y): vegetation."""
        if self.terrain is None:
            return pieces
        out = []
        for mesh, kind, var in pieces:
            m = mesh.copy()
            m.vertices = self.terrain.follow(mesh.vertices) - (0.0, 0.0, TERRAIN_SINK)
            out.append((m, kind, var))
        return out

    def pad(self, pieces, x, y, heading, z):
        """A building's pieces placed at (x, y, heading) on a level pad ``z`` above the
        highest ground under its footprint, with a foundation (kind ``plinth``) down to
        FOUNDATION_DEPTH below the lowest (shapes.place when flat)."""
        if self.terrain is None:
            return shapes.place(pieces, x, y, heading, z)
        v = np.concatenate([m.vertices for m, kind, _ in pieces if m.vertices[:, 2].min() < 0.5])
        lo, hi = v[:, :2].min(0), v[:, :2].max(0)
        g = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 5), np.linspace(lo[1], hi[1], 5)), -1).reshape(-1, 2)
        c, s = np.cos(heading), np.sin(heading)
        world = g @ np.array([[c, s], [-s, c]]) + (x, y)
        h = self.terrain.height(world)
        top, bottom = float(h.max()), float(h.min())
        depth = top - bottom + FOUNDATION_DEPTH + z
        plinth = shapes.slab(lo[0] + 0.05, lo[1] + 0.05, hi[0] - 0.05, hi[1] - 0.05, -depth, 0.0)
        return shapes.place(list(pieces) + [(plinth, "plinth", 0)], x, y, heading, top + z)

    def _part(self, name, cls, vertices, faces, uv, texture, fine):
        self.parts.append(Part(name, self.cfg.class_id(cls), len(self.parts) + 1,
                               vertices, faces, uv, texture, np.asarray(fine, np.uint8)))

    def add_object(self, name: str, cls: str, pieces: list[shapes.Piece], fine: str | None = None) -> None:
        """One part from ``pieces``; face fine ids from ``fine`` (a fine class name for
        every face) or, when None, from each piece's kind (:data:`KIND_FINE`)."""
        tris, swatch, normals, fines = [], [], [], []
        for mesh, kind, var in pieces:
            tris.append(mesh.triangles)
            normals.append(mesh.face_normals)
            swatch.append(np.full(len(mesh.faces), self.atlas.swatch(kind, var)))
            fines.append(np.full(len(mesh.faces), fine_class_id(fine or KIND_FINE[kind]), np.uint8))
        tri = np.concatenate(tris)
        uv = self.atlas.face_uv(tri, np.concatenate(normals), np.concatenate(swatch))
        self._part(name, cls, tri.reshape(-1, 3), np.arange(3 * len(tri), dtype=np.int32).reshape(-1, 3),
                   uv.reshape(-1, 2), "atlas", np.concatenate(fines))

    def add_ground(self, name: str, cls: str, mesh, fine: str, side: str | None = None) -> None:
        """One ground-textured part; its faces are of fine class ``fine``, except, when
        ``side`` is given, the faces not facing up (a slab's rim and underside)."""
        tri = mesh.triangles
        v = tri.reshape(-1, 3)
        ids = np.full(len(tri), fine_class_id(fine), np.uint8)
        if side is not None:
            ids[mesh.face_normals[:, 2] < 0.5] = fine_class_id(side)
        self._part(name, cls, v, np.arange(len(v), dtype=np.int32).reshape(-1, 3),
                   self.ground.uv(v[:, :2]), "ground", ids)


@register("neighborhood")
def generate_neighborhood(cfg: SceneConfig, rng: np.random.Generator) -> Scene:
    """Build the neighbourhood scene from ``cfg`` using only ``rng`` for randomness."""
    nb = cfg.neighborhood
    W, H = nb.size
    x_lo, y_lo, x_hi, y_hi = -W / 2, -H / 2, W / 2, H / 2
    rw, sw, kerb = nb.road_width, nb.sidewalk_width, nb.kerb_height
    atlas = Atlas()
    ground = GroundMap(x_lo, y_lo, W, H, cfg.ground_texture_resolution)
    # terrain and building variety draw from jumped copies of rng: rng's own stream,
    # hence the layout, is that of the flat, default-building scene of the same seed
    terrain = scene_terrain(cfg.terrain, (x_lo, y_lo, x_hi, y_hi), rng)
    variety = None if nb.default_variety else np.random.Generator(rng.bit_generator.jumped(2))
    b = _Builder(cfg, atlas, ground, terrain, variety)

    # bare ground over the whole map, fields beyond it (below, so the map wins)
    ground.fill_rect(x_lo, y_lo, x_hi, y_hi, BARE, rng, noise=0.25)
    if terrain is None:
        b.add_ground("ground", "background", shapes.quad(x_lo, y_lo, x_hi, y_hi, 0.0), "bare_ground")
    else:  # tiles of at most 2 * 10 * 10 triangles (the truths test faces per part)
        for (c, r), tile in terrain_tiles(terrain, x_lo, y_lo, x_hi, y_hi, -TERRAIN_SINK, cfg.terrain.cell, 10):
            b.add_ground(f"ground_{c}_{r}", "background", tile, "bare_ground")
    far = 3000.0
    if terrain is None:
        b.add_object("fields", "background", [(shapes.quad(-far, -far, far, far, -0.05), "field", 0)])
    else:  # a frame around the map only: the map's hollows dip below the plane
        ring = [(-far, -far, far, y_lo), (-far, y_hi, far, far), (-far, y_lo, x_lo, y_hi), (x_hi, y_lo, far, y_hi)]
        b.add_object("fields", "background", [(shapes.quad(*r, -0.05), "field", 0) for r in ring])

    xs = _road_lines(x_lo, x_hi, nb.block[0], rw, rng)
    ys = _road_lines(y_lo, y_hi, nb.block[1], rw, rng)
    z_road = GROUND_Z["road"]
    # --- roads: horizontal roads run the full width; vertical roads stop at them
    segments = []  # (x0, y0, x1, y1, axis) road rectangles
    for y in ys:
        segments.append((x_lo, y - rw / 2, x_hi, y + rw / 2, 0))
    y_cuts = np.concatenate([[y_lo], np.ravel([(y - rw / 2, y + rw / 2) for y in ys]), [y_hi]]).reshape(-1, 2)
    for x in xs:
        for ya, yb in y_cuts:
            segments.append((x - rw / 2, ya, x + rw / 2, yb, 1))
    segments = [sg for sg in segments if sg[2] > sg[0] and sg[3] > sg[1]]
    for k, (x0, y0, x1, y1, axis) in enumerate(segments):
        ground.fill_rect(x0, y0, x1, y1, ASPHALT, rng, noise=0.12)
        b.add_ground(f"road_{k}", "road", b.quad(x0, y0, x1, y1, z_road), "road")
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

    # --- traffic in lanes (every mode makes the same random draws, so the rest of the
    # scene is the same; "none" adds no vehicle, "moving" snaps vehicles onto the road
    # graph's lanes and drops those that would overlap or stand in a crossing)
    mode = cfg.traffic.mode
    graph = build_road_graph(xs, ys, (x_lo, y_lo, x_hi, y_hi), rw) if mode == "moving" else None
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
            pieces, kind = _vehicle_pieces(nb, rng)
            if mode == "none":
                continue
            sim = None
            if mode == "moving":
                sim = _lane_slot(graph, on_lane, pieces, px, py, lane_heading)
                if sim is None:
                    continue
                (px, py), heading = graph.lanes[sim[0]].pose(np.array([sim[1]]))[0][0], lane_heading
            _add_vehicle(b, f"traffic_{k}_{int(s)}", pieces, kind, px, py, heading, z_road, sim)

    # --- blocks
    xb = np.concatenate([[x_lo], xs, [x_hi]])
    yb = np.concatenate([[y_lo], ys, [y_hi]])
    for i in range(len(xb) - 1):
        for j in range(len(yb) - 1):
            bx0 = xb[i] + (rw / 2 if i > 0 else 0)
            bx1 = xb[i + 1] - (rw / 2 if i < len(xb) - 2 else 0)
            by0 = yb[j] + (rw / 2 if j > 0 else 0)
            by1 = yb[j + 1] - (rw / 2 if j < len(yb) - 2 else 0)
            edge = i == 0 or j == 0 or i == len(xb) - 2 or j == len(yb) - 2
            name = f"block_{i}_{j}"
            if bx1 - bx0 <= 2 * sw + 1 or by1 - by0 <= 2 * sw + 1:
                edge = True  # too small for a sidewalk ring: treat as outskirts
            if edge:
                _edge_zone(b, name, nb, rng, bx0, by0, bx1, by1)
                continue
            ground.fill_rect(bx0, by0, bx1, by1, SIDEWALK, rng, noise=0.06)
            b.add_ground(f"{name}_sidewalk", "road", b.slab(bx0, by0, bx1, by1, 0.0, kerb, sw + 0.3), "sidewalk",
                         side="kerb")
            ix0, iy0, ix1, iy1 = bx0 + sw, by0 + sw, bx1 - sw, by1 - sw
            u = rng.uniform()
            if u < nb.park_fraction:
                _park(b, name, nb, rng, ix0, iy0, ix1, iy1, kerb)
            elif u < nb.park_fraction + nb.large_building_fraction:
                _commercial(b, name, nb, rng, ix0, iy0, ix1, iy1, kerb)
            else:
                _residential(b, name, nb, rng, ix0, iy0, ix1, iy1, kerb)
            _street_trees(b, name, nb, rng, bx0, by0, bx1, by1, kerb)

    # --- baked sun shadows on the ground texture, under the scene's condition (lighting.py)
    condition = cfg.condition_spec()
    sun = sun_direction(condition.sun_azimuth, condition.sun_elevation)
    albedo = ground.image()
    # moving vehicles cast no baked shadow (it would stay behind as a ghost)
    moving = {v["part"] for v in b.vehicles if v["sim"] is not None}
    casters = [p.vertices[p.faces] for i, p in enumerate(b.parts)
               if p.texture == "atlas" and p.name != "fields" and i not in moving]
    bake = GroundBake(ground, np.concatenate(casters), terrain)
    textures = {"atlas": atlas.image(rng), "ground": albedo}
    shadowed = {"ground": bake.shadowed(condition)}
    allv = np.concatenate([p.vertices for p in b.parts if p.name != "fields"])
    bounds = np.array([allv.min(0), allv.max(0)])
    traffic = _traffic(b, graph, cfg, rng) if b.vehicles else None
    return Scene(tuple(b.parts), textures, cfg.classes, condition, sun, bounds, shadowed, bake=bake,
                 traffic=traffic)


def _traffic(b: _Builder, graph, cfg: SceneConfig, rng) -> Traffic:
    """The scene's vehicle records and, in ``moving`` mode, their simulation on the
    road graph (:func:`.roads.traffic_record`, shared with the other districts)."""
    from .roads import traffic_record

    return traffic_record(b, functools.partial(TrafficSim, graph), cfg, rng)


def _local_box(pieces) -> tuple[np.ndarray, np.ndarray]:
    """(size (3,), centre (3,)) of the axis-aligned box of ``pieces`` in their own frame."""
    v = np.concatenate([mesh.vertices for mesh, _, _ in pieces])
    lo, hi = v.min(0), v.max(0)
    return hi - lo, (hi + lo) / 2


def _lane_slot(graph, on_lane, pieces, x, y, heading):
    """(lane, centre arc length) for a vehicle placed at (x, y) along ``heading`` if it
    fits wholly on a lane of ``graph`` clear of the vehicles already there, else None."""
    where = graph.locate(x, y, heading)
    if where is None:
        return None
    lane, s = where
    length = float(_local_box(pieces)[0][0])
    if s - length / 2 < 0.5 or s + length / 2 > graph.lanes[lane].length - 0.5:
        return None
    for s2, l2 in on_lane.get(lane, []):
        if abs(s - s2) < (length + l2) / 2 + IDM_S0:
            return None
    on_lane.setdefault(lane, []).append((s, length))
    return lane, s


def _vehicle_pieces(nb, rng) -> tuple[list, str]:
    """A random car or truck in its own frame, and its kind."""
    if rng.uniform() < nb.truck_fraction:
        return shapes.truck(rng.uniform(6.5, 9.5), rng.uniform(2.3, 2.6), rng.uniform(3.0, 3.8),
                            int(rng.integers(9)), int(rng.integers(4))), "truck"
    return shapes.car(rng.uniform(3.9, 5.0), rng.uniform(1.7, 2.0), rng.uniform(1.4, 1.8),
                      int(rng.integers(9))), "car"


def _add_vehicle(b: _Builder, name, pieces, kind, x, y, heading, z, sim=None) -> None:
    """Add a vehicle part at (x, y, heading), ``z`` above the ground at (x, y) (level:
    on terrain its frame is not tilted to the slope); ``sim`` = (lane, arc) if it drives."""
    size, centre = _local_box(pieces)
    z = b.z(x, y, z)
    b.add_object(name, "vehicle", shapes.place(pieces, x, y, heading, z), fine=kind)
    b.vehicles.append({"part": len(b.parts) - 1, "kind": kind, "size": size, "centre": centre,
                       "origin": (float(x), float(y), float(z), float(heading)), "sim": sim})


def _vehicle(b: _Builder, name, nb, rng, x, y, heading, z) -> None:
    pieces, kind = _vehicle_pieces(nb, rng)
    _add_vehicle(b, name, pieces, kind, x, y, heading, z)


def _tree(b: _Builder, name, rng, x, y, z, scale=1.0) -> None:
    if rng.uniform() < 0.3:
        pieces = shapes.conifer(rng.uniform(6, 14) * scale, rng.uniform(1.5, 3.0) * scale, rng,
                                int(rng.integers(3)))
    else:
        pieces = shapes.deciduous_tree(rng.uniform(5, 12) * scale, rng.uniform(2.0, 4.5) * scale, rng,
                                       int(rng.integers(5)))
    b.add_object(name, "vegetation", b.follow(shapes.place(pieces, x, y, rng.uniform(0, 2 * np.pi), z)))


def _lawn(b: _Builder, name, rng, x0, y0, x1, y1, z) -> None:
    b.ground.fill_rect(x0, y0, x1, y1, GRASS[int(rng.integers(len(GRASS)))], rng, noise=0.18)
    b.add_ground(name, "vegetation", b.quad(x0, y0, x1, y1, z), "lawn")


def _edge_zone(b: _Builder, name, nb, rng, x0, y0, x1, y1) -> None:
    """Outskirts between the road grid and the map edge: bare ground and copses."""
    if x1 <= x0 or y1 <= y0:  # a small map may leave no room beyond the last road
        return
    area = (x1 - x0) * (y1 - y0)
    for k in range(rng.poisson(area / 600.0)):
        _tree(b, f"{name}_tree_{k}", rng, rng.uniform(x0, x1), rng.uniform(y0, y1), 0.0)
    for k in range(rng.poisson(area / 4000.0)):
        cx, cy = rng.uniform(x0, x1), rng.uniform(y0, y1)
        w, h = rng.uniform(10, 30, 2)
        _lawn(b, f"{name}_meadow_{k}", rng, max(x0, cx - w), max(y0, cy - h), min(x1, cx + w),
              min(y1, cy + h), 0.01 + 0.002 * k)


def _street_trees(b: _Builder, name, nb, rng, x0, y0, x1, y1, kerb) -> None:
    inset = nb.sidewalk_width / 2
    ring = [((x0, y0 + inset), (x1, y0 + inset)), ((x0, y1 - inset), (x1, y1 - inset)),
            ((x0 + inset, y0), (x0 + inset, y1)), ((x1 - inset, y0), (x1 - inset, y1))]
    k = 0
    for (ax, ay), (bx, by) in ring:
        length = np.hypot(bx - ax, by - ay)
        for s in np.arange(nb.street_tree_spacing / 2, length - 3, nb.street_tree_spacing):
            if rng.uniform() < 0.55:
                f = s / length
                _tree(b, f"{name}_street_tree_{k}", rng, ax + f * (bx - ax), ay + f * (by - ay), kerb, 0.8)
                k += 1


def _park(b: _Builder, name, nb, rng, x0, y0, x1, y1, kerb) -> None:
    _lawn(b, f"{name}_lawn", rng, x0, y0, x1, y1, kerb + LAWN_DZ)
    area = (x1 - x0) * (y1 - y0)
    centres = rng.uniform((x0, y0), (x1, y1), (max(1, int(area / 1500)), 2))
    for k in range(int(area / 90)):
        c = centres[rng.integers(len(centres))]
        x, y = np.clip(c + rng.normal(0, 10, 2), (x0 + 1, y0 + 1), (x1 - 1, y1 - 1))
        _tree(b, f"{name}_tree_{k}", rng, x, y, kerb, 1.2)


def _commercial(b: _Builder, name, nb, rng, x0, y0, x1, y1, kerb) -> None:
    b.ground.fill_rect(x0, y0, x1, y1, PARKING, rng, noise=0.1)
    b.add_ground(f"{name}_parking", "background", b.quad(x0, y0, x1, y1, kerb + LAWN_DZ), "parking")
    w, h = x1 - x0, y1 - y0
    n = 1 if min(w, h) < 50 else 2
    along_x = w >= h
    for k in range(n):  # buildings side by side along the long axis, parking in front
        if along_x:
            cx0, cx1 = x0 + k * w / n + 3, x0 + (k + 1) * w / n - 3
            cy0, cy1 = y0 + h * 0.35, y1 - 3
        else:
            cx0, cx1 = x0 + w * 0.35, x1 - 3
            cy0, cy1 = y0 + k * h / n + 3, y0 + (k + 1) * h / n - 3
        L, D = (cx1 - cx0) * rng.uniform(0.7, 0.95), (cy1 - cy0) * rng.uniform(0.7, 0.95)
        pieces = shapes.large_building(L, D, rng.uniform(8, 22), int(rng.integers(10)), int(rng.integers(2)), rng)
        if b.variety is not None and nb.varied_materials:
            pieces = _vary(pieces, b.variety)
        b.add_object(f"{name}_building_{k}", "building",
                     b.pad(pieces, (cx0 + cx1) / 2, (cy0 + cy1) / 2, 0.0, kerb))
    # parking stalls in the front strip, cars in some of them
    if along_x:
        stalls = [(x, y0 + 4.0, np.pi / 2) for x in np.arange(x0 + 4, x1 - 4, 3.0)]
    else:
        stalls = [(x0 + 4.0, y, 0.0) for y in np.arange(y0 + 4, y1 - 4, 3.0)]
    for k, (x, y, hd) in enumerate(stalls):
        if along_x:
            b.ground.fill_rect(x - 1.55, y - 2.7, x - 1.45, y + 2.7, LANE)
        else:
            b.ground.fill_rect(x - 2.7, y - 1.55, x + 2.7, y - 1.45, LANE)
        if rng.uniform() < 0.6:
            _vehicle(b, f"{name}_parked_{k}", nb, rng, x, y, hd + rng.normal(0, 0.03), kerb + LAWN_DZ)


def _residential(b: _Builder, name, nb, rng, x0, y0, x1, y1, kerb) -> None:
    """Two rows of lots along the block's long axis, each facing its street."""
    w, h = x1 - x0, y1 - y0
    along_x = w >= h
    length, depth = (w, h / 2) if along_x else (h, w / 2)
    # rows: (origin, a_dir, b_dir) with b pointing from the street into the lot
    if along_x:
        rows = [((x0, y0), (1, 0), (0, 1)), ((x0, y1), (1, 0), (0, -1))]
    else:
        rows = [((x0, y0), (0, 1), (1, 0)), ((x1, y0), (0, 1), (-1, 0))]
    lot = 0
    for origin, adir, bdir in rows:
        o, ad, bd = np.array(origin), np.array(adir, float), np.array(bdir, float)

        def world(a, bb):
            return o + a * ad + bb * bd

        edges = [0.0]
        while edges[-1] < length:
            edges.append(edges[-1] + rng.uniform(*nb.lot_width))
        edges[-1] = length
        if len(edges) > 2 and edges[-1] - edges[-2] < nb.lot_width[0] * 0.6:
            edges.pop(-2)
        heading = np.arctan2(ad[1], ad[0])
        for a0, a1 in zip(edges[:-1], edges[1:]):
            lname = f"{name}_lot_{lot}"
            lot += 1
            p, q = world(a0, 0), world(a1, depth)
            _lawn(b, f"{lname}_lawn", rng, min(p[0], q[0]), min(p[1], q[1]), max(p[0], q[0]),
                  max(p[1], q[1]), kerb + LAWN_DZ)
            width = a1 - a0
            setback = rng.uniform(4.0, 7.0)
            hl = min(rng.uniform(*nb.house_footprint), width - 5.0)
            hd = min(rng.uniform(*nb.house_footprint), depth - setback - 2.0)
            if hl < 4 or hd < 4:
                continue
            ha = a0 + 1.0 + rng.uniform(0, max(0.0, width - hl - 5.0))  # house start along a
            hc = world(ha + hl / 2, setback + hd / 2)
            wall_h = rng.uniform(*nb.house_height)
            roof = "gable" if rng.uniform() < 0.6 else "hip"
            if tuple(nb.roof_styles) != ("gable", "hip"):
                roof = nb.roof_styles[int(b.variety.integers(len(nb.roof_styles)))]
            pieces = shapes.house(hl, hd, wall_h, rng.uniform(1.5, 3.5), roof,
                                  int(rng.integers(10)), int(rng.integers(6)))
            if b.variety is not None:
                # +1 when the street is on the house frame's +y side, -1 on its -y side
                front = -float(np.dot((-ad[1], ad[0]), bd))
                pieces = _house_extras(b, nb, pieces, hl, hd, setback, front)
            b.add_object(f"{lname}_house", "building", b.pad(pieces, hc[0], hc[1], heading, kerb))
            # driveway beside the house towards the street
            da = ha + hl + 0.5
            if da + 3.2 <= a1 - 0.3:
                dlen = setback + hd * 0.6
                p, q = world(da, 0), world(da + 3.0, dlen)
                rx0, ry0, rx1, ry1 = min(p[0], q[0]), min(p[1], q[1]), max(p[0], q[0]), max(p[1], q[1])
                b.ground.fill_rect(rx0, ry0, rx1, ry1, DRIVEWAY, rng, noise=0.08)
                b.add_ground(f"{lname}_driveway", "background", b.quad(rx0, ry0, rx1, ry1, kerb + DRIVE_DZ),
                             "driveway")
                _garage(b, nb, f"{lname}_garage", world, heading, da, setback, hd, kerb)
                if rng.uniform() < nb.parked_car_probability:
                    c = world(da + 1.5, 3.2)
                    hd_car = np.arctan2(bd[1], bd[0]) + (np.pi if rng.uniform() < 0.5 else 0)
                    _vehicle(b, f"{lname}_car", nb, rng, c[0], c[1], hd_car, kerb + DRIVE_DZ)
            else:
                da = -100.0
            # garden trees, kept off the house and the driveway
            n_trees = int(rng.integers(nb.trees_per_lot[0], nb.trees_per_lot[1] + 1))
            for k in range(n_trees):
                for _ in range(10):
                    ta, tb = rng.uniform(a0 + 1.5, a1 - 1.5), rng.uniform(1.5, depth - 1.5)
                    in_house = ha - 2 < ta < ha + hl + 2 and setback - 2 < tb < setback + hd + 2
                    in_drive = da - 1.5 < ta < da + 4.5
                    if not (in_house or in_drive):
                        t = world(ta, tb)
                        _tree(b, f"{lname}_tree_{k}", rng, t[0], t[1], kerb + LAWN_DZ)
                        break
            if rng.uniform() < nb.hedge_probability:  # hedge along the lot's side boundary
                hlen = depth * rng.uniform(0.4, 0.8)
                c = world(a1 - 0.5, depth - hlen / 2 - 0.5)
                hedge = shapes.shrub_row(hlen, 0.9, rng.uniform(1.0, 1.8), int(rng.integers(2)))
                b.add_object(f"{lname}_hedge", "vegetation",
                             b.follow(shapes.place(hedge, c[0], c[1], np.arctan2(bd[1], bd[0]), kerb + LAWN_DZ)))


# --------------------------------------------------------------------------- variety
def _vary(pieces, vr: np.random.Generator):
    """Pieces with their wall, roof and flat-roof swatches swapped for varied ones
    (textures.VARIED): one draw per material kind for the whole building."""
    pick = {}
    out = []
    for mesh, kind, var in pieces:
        vk = kind + "_v"
        if vk in VARIED:
            if kind not in pick:
                pick[kind] = int(vr.integers(VARIED[vk][1]))
            out.append((mesh, vk, pick[kind] + (var if kind == "flatroof" else 0)))
        else:
            out.append((mesh, kind, var))
    return out


def _house_extras(b: _Builder, nb, pieces, hl, hd, setback, front):
    """A house's porch (on its street side, the house frame's ``front`` * y) and varied
    materials, drawn from the variety generator (the layout's draws are untouched)."""
    vr = b.variety
    if nb.porch_probability > 0 and vr.uniform() < nb.porch_probability:
        pl = min(hl * vr.uniform(0.35, 0.6), 6.0)
        pd = min(vr.uniform(1.6, 2.4), setback - 1.0)
        px = vr.uniform(-hl / 2 + pl / 2, hl / 2 - pl / 2)
        pieces = list(pieces) + shapes.porch(pl, pd, vr.uniform(2.4, 2.9), px, front * hd / 2, front,
                                             pieces[0][2], pieces[1][2])
    if nb.varied_materials:
        pieces = _vary(pieces, vr)
    return pieces


def _garage(b: _Builder, nb, name, world, heading, da, setback, hd, kerb) -> None:
    """A detached garage at the house end of the driveway (lot frame a along the street,
    b into the lot; the driveway is a in [da, da + 3]), clear of the parked car."""
    if b.variety is None or nb.garage_probability == 0 or b.variety.uniform() >= nb.garage_probability:
        return
    vr = b.variety
    b0 = max(setback + 0.5, 6.2)
    depth = min(vr.uniform(5.5, 6.5), setback + hd - b0)
    if depth < 4.5:
        return
    pieces = shapes.garage(3.4, depth, vr.uniform(2.4, 2.9), int(vr.integers(10)))
    if nb.varied_materials:
        pieces = _vary(pieces, vr)
    c = world(da + 1.5, b0 + depth / 2)
    b.add_object(name, "building", b.pad(pieces, c[0], c[1], heading, kerb))
