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

Opt-in street network (``NeighborhoodConfig.streets: organic``, docs/districts.md): the
grid grown into curved streets, T-junctions and cul-de-sacs (:func:`.roads.organic_network`),
built by :func:`_organic_streets`: carriageways, sidewalks with kerbs, crossing squares and
turning circles as strips along the exact centre lines, lots and houses along the curves
(kept apart by an occupancy raster), traffic on the curved lanes (:func:`.roads.path_graph`,
:class:`.roads.LaneSim`).  The grid's code path and draws are untouched.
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

    def heights(self, xy: np.ndarray, dz: float) -> np.ndarray:
        """(N,) world z ``dz`` above the ground at ``xy`` (N, 2) metres."""
        if self.terrain is None:
            return np.full(len(xy), float(dz))
        return self.terrain.height(np.asarray(xy, np.float64)) + dz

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
    from .roads import finish_scene  # roads imports this module's builder

    nb = cfg.neighborhood
    W, H = nb.size
    x_lo, y_lo, x_hi, y_hi = -W / 2, -H / 2, W / 2, H / 2
    rw = nb.road_width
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

    if nb.streets == "organic":  # curved streets, T-junctions and cul-de-sacs (docs/districts.md)
        from .roads import LaneSim, traffic_record

        graph = _organic_streets(b, cfg, rng, (x_lo, y_lo, x_hi, y_hi))
        return finish_scene(b, cfg, atlas, ground, rng, lambda: traffic_record(
            b, lambda *a: LaneSim(graph, rw / 2, 1, *a), cfg, rng))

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
            suburb_block(b, name, nb, rng, bx0, by0, bx1, by1, edge)

    return finish_scene(b, cfg, atlas, ground, rng, lambda: _traffic(b, graph, cfg, rng))


def suburb_block(b: _Builder, name, nb, rng, x0, y0, x1, y1, edge: bool) -> None:
    """One block of the suburb between the streets, (x0, y0)-(x1, y1) metres: outskirts
    (trees and meadows) at the map edge or when too small for a sidewalk ring, else a
    raised slab with a sidewalk rim holding a park, a commercial lot or two rows of
    residential lots, and street trees (the mixed district builds its suburb with it)."""
    sw, kerb = nb.sidewalk_width, nb.kerb_height
    if edge or x1 - x0 <= 2 * sw + 1 or y1 - y0 <= 2 * sw + 1:
        _edge_zone(b, name, nb, rng, x0, y0, x1, y1)
        return
    b.ground.fill_rect(x0, y0, x1, y1, SIDEWALK, rng, noise=0.06)
    b.add_ground(f"{name}_sidewalk", "road", b.slab(x0, y0, x1, y1, 0.0, kerb, sw + 0.3), "sidewalk", side="kerb")
    ix0, iy0, ix1, iy1 = x0 + sw, y0 + sw, x1 - sw, y1 - sw
    u = rng.uniform()
    if u < nb.park_fraction:
        _park(b, name, nb, rng, ix0, iy0, ix1, iy1, kerb)
    elif u < nb.park_fraction + nb.large_building_fraction:
        _commercial(b, name, nb, rng, ix0, iy0, ix1, iy1, kerb)
    else:
        _residential(b, name, nb, rng, ix0, iy0, ix1, iy1, kerb)
    _street_trees(b, name, nb, rng, x0, y0, x1, y1, kerb)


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


def _garage_pieces(b: _Builder, nb, setback, hd):
    """The pieces of a detached garage behind a house ``setback`` m from the street with
    depth ``hd`` m, its start ``b0`` and depth (metres into the lot), or None when the lot
    gets none or has no room; draws from ``b.variety`` (every street network the same)."""
    if b.variety is None or nb.garage_probability == 0 or b.variety.uniform() >= nb.garage_probability:
        return None
    vr = b.variety
    b0 = max(setback + 0.5, 6.2)
    depth = min(vr.uniform(5.5, 6.5), setback + hd - b0)
    if depth < 4.5:
        return None
    pieces = shapes.garage(3.4, depth, vr.uniform(2.4, 2.9), int(vr.integers(10)))
    if nb.varied_materials:
        pieces = _vary(pieces, vr)
    return pieces, b0, depth


def _garage(b: _Builder, nb, name, world, heading, da, setback, hd, kerb) -> None:
    """A detached garage at the house end of the driveway (lot frame a along the street,
    b into the lot; the driveway is a in [da, da + 3]), clear of the parked car."""
    drawn = _garage_pieces(b, nb, setback, hd)
    if drawn is None:
        return
    pieces, b0, depth = drawn
    c = world(da + 1.5, b0 + depth / 2)
    b.add_object(name, "building", b.pad(pieces, c[0], c[1], heading, kerb))


# --------------------------------------------------------------------------- organic streets
#: radius of a cul-de-sac's turning circle (asphalt), metres: a U-turning truck (its box
#: swings ~6 m from the node centre on a 9 m road) stays well inside
BULB_RADIUS = 12.0
#: road and sidewalk parts are cut into pieces at most this long along the street (m)
STREET_CHUNK = 40.0
#: depth range of a lot along a curved street, metres (shrunk where the space ends)
LOT_DEPTH = (22.0, 28.0)
#: metres per cell of the occupancy raster that keeps lots, houses and trees apart
OCC_RES = 0.5


def _left(hd) -> np.ndarray:
    """(..., 2) unit vectors left of the headings ``hd`` (...,) radians."""
    hd = np.asarray(hd, np.float64)
    return np.stack([-np.sin(hd), np.cos(hd)], -1)


def _lattice(a0: float, a1: float, step: float) -> np.ndarray:
    n = max(1, int(np.ceil(abs(a1 - a0) / step - 1e-9)))
    return np.linspace(a0, a1, n + 1)


class _Occupancy:
    """A raster over the map (``OCC_RES`` m cells) of what owns the ground: 0 free, -1 a
    street (carriageway, sidewalk, turning circle), k > 0 lot k, -k - 1 the buildings,
    driveways and hedges of lot k.  Polygons (K, 2) world metres are rasterised with
    OpenCV (every cell whose centre is inside, plus the boundary)."""

    def __init__(self, x0, y0, x1, y1):
        self.x0, self.y0, self.x1, self.y1 = x0, y0, x1, y1
        self.lab = np.zeros((int(np.ceil((y1 - y0) / OCC_RES)), int(np.ceil((x1 - x0) / OCC_RES))), np.int32)

    def _window(self, poly):
        import cv2

        px = (np.asarray(poly, np.float64) - (self.x0, self.y0)) / OCC_RES - 0.5  # cell centres at integers
        h, w = self.lab.shape
        c0, r0 = np.clip(np.floor(px.min(0)).astype(int) - 1, 0, (w, h))
        c1, r1 = np.clip(np.ceil(px.max(0)).astype(int) + 2, 0, (w, h))
        m = np.zeros((max(r1 - r0, 0), max(c1 - c0, 0)), np.uint8)
        if m.size:
            cv2.fillPoly(m, [np.round((px - (c0, r0)) * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
        return (slice(r0, r1), slice(c0, c1)), m.astype(bool)

    def inside(self, poly, margin: float = 1.0) -> bool:
        """Whether every vertex of ``poly`` (K, 2) lies ``margin`` metres inside the map."""
        p = np.asarray(poly)
        return bool(np.all((p[:, 0] >= self.x0 + margin) & (p[:, 0] <= self.x1 - margin)
                           & (p[:, 1] >= self.y0 + margin) & (p[:, 1] <= self.y1 - margin)))

    def labels(self, poly) -> np.ndarray:
        sl, m = self._window(poly)
        return self.lab[sl][m]

    def claim(self, poly, label: int) -> None:
        sl, m = self._window(poly)
        self.lab[sl][m] = label

    def only(self, poly, label: int) -> bool:
        """Whether ``poly`` covers cells and all of them are ``label``'s."""
        lab = self.labels(poly)
        return bool(lab.size) and bool(np.all(lab == label))


def _box(c, heading, half_l, half_w) -> np.ndarray:
    """(4, 2) corners of a rectangle centred at ``c`` (2,), long axis along ``heading``."""
    t = np.array([np.cos(heading), np.sin(heading)])
    n = np.array([-t[1], t[0]])
    return np.array([c + half_l * t + half_w * n, c - half_l * t + half_w * n, c - half_l * t - half_w * n,
                     c + half_l * t - half_w * n])


def _mesh_up(v3: np.ndarray, faces: np.ndarray):
    """Trimesh of ``faces`` (F, 3) on ``v3`` (V, 3), each face turned to face up (+z)."""
    import trimesh

    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    p = v3[:, :2]
    e1, e2 = p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]]
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    faces = faces[np.abs(area) > 1e-10]
    flip = (area[np.abs(area) > 1e-10] < 0)
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return trimesh.Trimesh(v3, faces.astype(np.int32), process=False)


def _grid_mesh_faces(n: int, m: int) -> np.ndarray:
    """Two triangles per cell of an (n, m) vertex grid stored row-major."""
    i, j = np.meshgrid(np.arange(n - 1), np.arange(m - 1), indexing="ij")
    a = (i * m + j).ravel()
    return np.concatenate([np.stack([a, a + m, a + m + 1], 1), np.stack([a, a + m + 1, a + 1], 1)])


def _walls(b: "_Builder", edge: np.ndarray, outward: np.ndarray, top: float, bottom: float):
    """Vertical quads along the polyline ``edge`` (N, 2) from ``bottom`` to ``top`` above
    the ground, each facing ``outward`` (N, 2) (the mean of its two ends)."""
    import trimesh

    n = len(edge)
    zb, zt = b.heights(edge, bottom), b.heights(edge, top)
    v = np.concatenate([np.column_stack([edge, zb]), np.column_stack([edge, zt])])
    k = np.arange(n - 1)
    f = np.concatenate([np.stack([k, k + 1, n + k + 1], 1), np.stack([k, n + k + 1, n + k], 1)])
    normal = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])[:, :2]
    out = (outward[k] + outward[k + 1]) / 2
    flip = np.concatenate([(normal[:len(k)] * out).sum(1), (normal[len(k):] * out).sum(1)]) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    return trimesh.Trimesh(v, f.astype(np.int32), process=False)


class _Street:
    """A road's centre line as a driving piece (exact poses at any arc length)."""

    def __init__(self, path):
        from .traffic import Piece

        self.path, self.length = path, path.length
        self.piece = Piece(tuple(path.segments), path.length)

    def pose(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xy (N, 2), heading (N,), curvature (N,) 1/m, > 0 turning left) at arc lengths s (N,)."""
        return self.piece.pose(np.atleast_1d(np.asarray(s, np.float64)))

    def stations(self, t0: float, t1: float, line_step: float, arc_step: float = 1.0) -> np.ndarray:
        """Arc lengths from t0 to t1: every segment end, at most ``arc_step`` apart on
        arcs and ``line_step`` on lines."""
        s, a = [t0, t1], 0.0
        for seg in self.path.segments:
            lo, hi = max(a, t0), min(a + seg.length, t1)
            if hi > lo:
                s.extend(_lattice(lo, hi, arc_step if seg.kind == "arc" else line_step))
            a += seg.length
        return np.unique(np.round(np.asarray(s), 6))


def _organic_streets(b: "_Builder", cfg: SceneConfig, rng, bounds):
    """Lay the organic street network (roads.organic_network), its lots, houses, trees
    and traffic on builder ``b`` over the map ``bounds`` (x0, y0, x1, y1) metres; returns
    the road graph (:class:`.traffic.RoadGraph` of :func:`.roads.path_graph`; None
    without streets)."""
    from .roads import Path, lane_traffic, organic_network, path_graph
    from .textures import value_noise

    nb = cfg.neighborhood
    x_lo, y_lo, x_hi, y_hi = bounds
    rw, sw, kerb = nb.road_width, nb.sidewalk_width, nb.kerb_height
    h = rw / 2
    flat = b.terrain is None
    line_step = np.inf if flat else b.cell
    xs = _road_lines(x_lo, x_hi, nb.block[0], rw, rng)
    ys = _road_lines(y_lo, y_hi, nb.block[1], rw, rng)
    # a turning circle on the outermost lines stays on the map: lines nearer its edge move in
    room = BULB_RADIUS + sw + 1.0
    xs, ys = (_inside_lines(v, lo + room, hi - room, nb.lot_width[0] + rw) for v, lo, hi in
              ((xs, x_lo, x_hi), (ys, y_lo, y_hi)))
    net = organic_network(xs, ys, rw, rng, bulb=BULB_RADIUS)
    occ = _Occupancy(x_lo, y_lo, x_hi, y_hi)
    noise = value_noise(b.ground.shape, rng, octaves=(8, 32, 128))
    paint = _Painter(b.ground, noise)
    a_bulb = float(np.sqrt(BULB_RADIUS ** 2 - h ** 2))  # a dead end's strip ends this far from its node
    across = _lattice(-h, h, b.cell if not flat else np.inf)  # cross offsets of a carriageway's vertices
    side_off = _lattice(h, h + sw, b.cell if not flat else np.inf)
    streets = [_Street(p) for _, _, p in net.roads]
    trims = [(a_bulb if net.dead_end[n0] else h, a_bulb if net.dead_end[n1] else h) for n0, n1, _ in net.roads]

    # --- carriageways and sidewalks, in pieces of at most STREET_CHUNK metres
    for k, (st, (t0, t1)) in enumerate(zip(streets, trims)):
        s_all = st.stations(t0, st.length - t1, line_step)
        cuts = t0 + STREET_CHUNK * np.arange(1, int((st.length - t1 - t0) // STREET_CHUNK) + 1)
        s_all = np.unique(np.round(np.concatenate([s_all, cuts[cuts < st.length - t1 - 1.0]]), 6))
        bounds_k = np.concatenate([[t0], cuts[cuts < st.length - t1 - 1.0], [st.length - t1]])
        # sidewalks start where a crossing's sidewalk corners end (sw further), at a
        # dead end where the turning circle's ring begins (the chord)
        w0 = t0 + (sw if t0 == h else 0.0)
        w1 = st.length - t1 - (sw if t1 == h else 0.0)
        for c, (c0, c1) in enumerate(zip(bounds_k[:-1], bounds_k[1:])):
            s = s_all[(s_all >= c0 - 1e-6) & (s_all <= c1 + 1e-6)]
            xy, hd, _ = st.pose(s)
            b.add_ground(f"road_{k}_{c}", "road", _ribbon(b, xy, hd, across, GROUND_Z["road"]), "road")
            lo_w, hi_w = max(c0, w0), min(c1, w1)
            if hi_w - lo_w < 0.05:
                continue
            s = np.unique(np.concatenate([[lo_w, hi_w], s[(s > lo_w) & (s < hi_w)]]))
            xy, hd, _ = st.pose(s)
            pieces = [_raised_ribbon(b, xy, hd, side_off, kerb), _raised_ribbon(b, xy, hd, -side_off[::-1], kerb)]
            b.add_ground(f"sidewalk_{k}_{c}", "road", _concat(pieces), "sidewalk", side="kerb")
        s = st.stations(t0, st.length - t1, 4.0, 1.0)
        xy, hd, _ = st.pose(s)
        lf = _left(hd)
        paint.add("sidewalk", _outline(xy + (h + sw) * lf, xy - (h + sw) * lf))
        paint.add("asphalt", _outline(xy + h * lf, xy - h * lf))
        occ.claim(_outline(xy + (h + sw) * lf, xy - (h + sw) * lf), -1)
        # dashed centre line, 3 m dashes every 9 m, clear of the crossings
        s = np.arange(t0 + 3.0, st.length - t1 - 3.0, 0.5)
        if len(s):
            xy, _, _ = st.pose(s)
            dash = ((s - t0 - 3.0) % 9.0) < 3.0
            for run in np.split(np.arange(len(s)), np.flatnonzero(np.diff(dash.astype(int))) + 1):
                if dash[run[0]] and len(run) > 1:
                    paint.line(xy[run], 0.16)

    # --- nodes: crossing squares (sidewalk corners, a straight kerb where no road) and turning circles
    for n, c in enumerate(net.nodes):
        dirs = net.directions(n)
        name = f"node_{n}"
        if not dirs:  # a map with room for a single crossing: no street at all
            continue
        if net.dead_end[n]:
            d_in = -dirs[0]
            disc, ring, disc_poly = _turning_circle(b, c, d_in, h, sw, kerb, across)
            b.add_ground(f"road_{name}", "road", disc, "road")
            b.add_ground(f"{name}_sidewalk", "road", ring, "sidewalk", side="kerb")
            circle = c + (BULB_RADIUS + sw) * _left(np.linspace(0, 2 * np.pi, 73))
            paint.add("sidewalk", circle)
            paint.add("asphalt", disc_poly)
            occ.claim(circle, -1)
            continue
        sx = np.array([c[0] - h, c[0] + h]) if flat else _lattice(c[0] - h, c[0] + h, b.cell)
        sq = _ribbon(b, np.column_stack([sx, np.full(len(sx), c[1])]), np.zeros(len(sx)), across, GROUND_Z["road"])
        b.add_ground(f"road_{name}", "road", sq, "road")
        rects = [(c[0] + qx * h, c[1] + qy * h, c[0] + qx * (h + sw), c[1] + qy * (h + sw))
                 for qx in (-1, 1) for qy in (-1, 1)]
        for d in AXIS_DIRS:
            if not any(np.allclose(d, e) for e in dirs):
                lo, hi = c + h * d - h * np.abs(d[::-1]), c + (h + sw) * d + h * np.abs(d[::-1])
                rects.append((lo[0], lo[1], hi[0], hi[1]))
        b.add_ground(f"{name}_sidewalk", "road", _concat([_raised_rect(b, *r, kerb) for r in rects]), "sidewalk",
                     side="kerb")
        outer = np.array([c + (-h - sw, -h - sw), c + (h + sw, -h - sw), c + (h + sw, h + sw), c + (-h - sw, h + sw)])
        paint.add("sidewalk", outer)
        paint.add("asphalt", np.array([c + (-h, -h), c + (h, -h), c + (h, h), c + (-h, h)]))
        occ.claim(outer, -1)
    paint.flush(rng)

    # --- lots round the turning circles (pie-shaped), then along both sides of every street
    lots = _LotMaker(b, nb, rng, occ, paint)
    for n, c in enumerate(net.nodes):
        if net.dead_end[n]:
            d_in = -net.directions(n)[0]
            phi = float(np.arccos(-a_bulb / (BULB_RADIUS + sw)))
            a0 = float(np.arctan2(d_in[1], d_in[0])) - phi
            start = c + BULB_RADIUS * np.array([np.cos(a0), np.sin(a0)])
            arc = Path((float(start[0]), float(start[1])), a0 + np.pi / 2).turn(BULB_RADIUS, 2 * phi)
            # counter-clockwise round the circle: the lots lie to the right (outside)
            lots.along(f"node_{n}_circle", _Street(arc), 2.0, arc.length - 2.0, -1, sw, min_width=10.0)
    for k, (st, (t0, t1)) in enumerate(zip(streets, trims)):
        lo = t0 + (sw + 0.8 if t0 == h else BULB_RADIUS + sw - a_bulb + 0.8)
        hi = st.length - t1 - (sw + 0.8 if t1 == h else BULB_RADIUS + sw - a_bulb + 0.8)
        for side in (1, -1):
            lots.along(f"street_{k}_{'lr'[side < 0]}", st, lo, hi, side, h + sw)
    paint.flush(rng)

    # --- street trees on the sidewalks, copses where the ground is free
    for k, (st, (t0, t1)) in enumerate(zip(streets, trims)):
        j = 0
        for side in (1, -1):
            for s in np.arange(t0 + nb.street_tree_spacing / 2, st.length - t1 - 3.0, nb.street_tree_spacing):
                if rng.uniform() < 0.55:
                    xy, hd, _ = st.pose([s])
                    p = xy[0] + side * (h + sw / 2) * _left(hd[0])
                    _tree(b, f"street_{k}_street_tree_{j}", rng, p[0], p[1], kerb, 0.8)
                    j += 1
    free = float((occ.lab == 0).mean()) * (x_hi - x_lo) * (y_hi - y_lo)
    j = 0
    for _ in range(rng.poisson(free / 900.0)):
        x, y = rng.uniform(x_lo + 2, x_hi - 2), rng.uniform(y_lo + 2, y_hi - 2)
        if occ.only(_box(np.array([x, y]), 0.0, 4.0, 4.0), 0):
            _tree(b, f"copse_tree_{j}", rng, x, y, 0.0)
            j += 1

    # --- traffic in the lanes of the curved streets (the same draws in every mode)
    if not net.roads:
        return None
    graph = path_graph(net.nodes, net.roads, rw)
    lane_traffic(b, graph, range(len(graph.lanes)), nb.cars_per_road_km / 2, rng, cfg.traffic.mode,
                 GROUND_Z["road"], nb.truck_fraction)
    return graph


def _inside_lines(lines: np.ndarray, lo: float, hi: float, gap: float) -> np.ndarray:
    """Sorted road lines moved into [lo, hi] (metres), dropping any that comes within
    ``gap`` of the one before it."""
    out: list[float] = []
    for v in np.clip(np.sort(lines), lo, hi) if hi >= lo else []:
        if not out or v - out[-1] >= gap:
            out.append(float(v))
    return np.array(out)


AXIS_DIRS = tuple(np.array(a, float) for a in ((1, 0), (0, 1), (-1, 0), (0, -1)))


def _concat(meshes):
    import trimesh

    return trimesh.util.concatenate(meshes)


def _outline(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Closed polygon (K, 2) of a ribbon from its left and right edges (N, 2)."""
    return np.concatenate([left, right[::-1]])


def _ribbon(b: "_Builder", xy: np.ndarray, hd: np.ndarray, offsets: np.ndarray, dz: float):
    """Upward mesh over the ribbon swept by ``offsets`` (M,) metres left of the stations
    ``xy`` (N, 2) with headings ``hd`` (N,), ``dz`` above the ground (vertices on it)."""
    P = xy[:, None, :] + np.asarray(offsets)[None, :, None] * _left(hd)[:, None, :]
    v = P.reshape(-1, 2)
    return _mesh_up(np.column_stack([v, b.heights(v, dz)]), _grid_mesh_faces(len(xy), len(offsets)))


def _raised_ribbon(b: "_Builder", xy, hd, offsets, top: float, caps: bool = False):
    """A ribbon raised to ``top`` (a sidewalk) with vertical sides along both edges from
    the ground (on terrain 0.3 m below it) and, with ``caps``, across both ends."""
    bottom = 0.0 if b.terrain is None else -0.3
    lf = _left(hd)
    sign = 1.0 if offsets[-1] > offsets[0] else -1.0
    parts = [_ribbon(b, xy, hd, offsets, top),
             _walls(b, xy + offsets[0] * lf, -sign * lf, top, bottom),
             _walls(b, xy + offsets[-1] * lf, sign * lf, top, bottom)]
    if caps:
        for i, out in ((0, -1.0), (-1, 1.0)):
            t = np.array([np.cos(hd[i]), np.sin(hd[i])])
            e = xy[i] + np.asarray(offsets)[:, None] * lf[i]
            parts.append(_walls(b, e, np.tile(out * t, (len(e), 1)), top, bottom))
    return _concat(parts)


def _raised_rect(b: "_Builder", x0, y0, x1, y1, top: float):
    """An axis-aligned raised rectangle (a sidewalk corner) with sides all round."""
    x0, x1 = min(x0, x1), max(x0, x1)
    y0, y1 = min(y0, y1), max(y0, y1)
    xs = _lattice(x0, x1, b.cell) if b.terrain is not None else np.array([x0, x1])
    xy = np.column_stack([xs, np.full(len(xs), (y0 + y1) / 2)])
    half = (y1 - y0) / 2
    across = _lattice(-half, half, b.cell) if b.terrain is not None else np.array([-half, half])
    return _raised_ribbon(b, xy, np.zeros(len(xs)), across, top, caps=True)


def _turning_circle(b: "_Builder", c, d_in, h, sw, kerb, across):
    """A cul-de-sac's turning circle at node ``c`` entered along ``d_in`` (unit): the
    asphalt disc of BULB_RADIUS cut by the line where the road's strip ends (a chord
    ``sqrt(R^2 - h^2)`` back from the centre, so strip and disc meet edge to edge), and
    its sidewalk ring (R .. R + sw) cut by the same line, kerbs on both sides.
    Returns (disc mesh, ring mesh, disc outline (K, 2))."""
    R = BULB_RADIUS
    a = np.sqrt(R * R - h * h)
    base = float(np.arctan2(d_in[1], d_in[0]))
    phi_i = float(np.arccos(-a / R))
    n = max(8, int(np.ceil(2 * phi_i * R / 1.0)))
    ang = base + np.linspace(-phi_i, phi_i, n + 1)
    arc = c + R * np.stack([np.cos(ang), np.sin(ang)], 1)
    xd, yd = np.asarray(d_in, float), _left(base)
    chord = c - a * xd + across[::-1][1:-1, None] * yd  # from +h to -h, inner points only
    boundary = np.concatenate([arc, chord])
    rings = _lattice(0.0, 1.0, b.cell / R) if b.terrain is not None else np.array([0.0, 1.0])
    K = len(boundary)
    pts = [np.asarray(c, float)[None]] + [c + t * (boundary - c) for t in rings[1:]]
    v = np.concatenate(pts)
    j = np.arange(K)
    faces = [np.stack([np.zeros(K, int), 1 + j, 1 + (j + 1) % K], 1)]
    for r in range(1, len(rings) - 1):
        o0, o1 = 1 + (r - 1) * K, 1 + r * K
        j1 = (j + 1) % K
        faces += [np.stack([o0 + j, o1 + j, o1 + j1], 1), np.stack([o0 + j, o1 + j1, o0 + j1], 1)]
    disc = _mesh_up(np.column_stack([v, b.heights(v, GROUND_Z["road"])]), np.concatenate(faces))
    # sidewalk ring: inner edge on the circle up to the chord, outer edge likewise
    phi_o = float(np.arccos(-a / (R + sw)))
    t = np.linspace(-1.0, 1.0, n + 1)
    inner = c + R * np.stack([np.cos(base + t * phi_i), np.sin(base + t * phi_i)], 1)
    outer = c + (R + sw) * np.stack([np.cos(base + t * phi_o), np.sin(base + t * phi_o)], 1)
    bottom = 0.0 if b.terrain is None else -0.3
    rows = _lattice(0.0, 1.0, b.cell / sw) if b.terrain is not None and sw > b.cell else np.array([0.0, 1.0])
    grid = np.concatenate([inner + f * (outer - inner) for f in rows])  # row-major: rows x (n + 1)
    top = _mesh_up(np.column_stack([grid, b.heights(grid, kerb)]), _grid_mesh_faces(len(rows), n + 1))
    out_i = (c - inner) / R  # the inner side faces the centre
    out_o = (outer - c) / (R + sw)
    ends = []
    for i in (0, -1):  # both ends lie on the chord and face back along the road
        ends.append(_walls(b, np.array([inner[i], outer[i]]), np.tile(-xd, (2, 1)), kerb, bottom))
    ring = _concat([top, _walls(b, inner, out_i, kerb, bottom), _walls(b, outer, out_o, kerb, bottom)] + ends)
    return disc, ring, boundary


class _Painter:
    """Paints ground materials into the ground map: polygons gathered per material
    and filled together (OpenCV fillPoly), coloured with one shared noise field."""

    COLORS = {"asphalt": (ASPHALT, 0.12), "sidewalk": (SIDEWALK, 0.06), "driveway": (DRIVEWAY, 0.08)}

    def __init__(self, ground: GroundMap, noise: np.ndarray):
        self.g, self.noise = ground, noise
        self.polys: dict[str, list] = {}
        self.lines: list = []
        self.lawns: list = []

    def add(self, material: str, poly) -> None:
        self.polys.setdefault(material, []).append(np.asarray(poly, float))

    def line(self, pts, width: float) -> None:
        self.lines.append((np.asarray(pts, float), width))

    def lawn(self, poly, color) -> None:
        self.lawns.append((np.asarray(poly, float), color))

    def _mask(self, polys) -> np.ndarray:
        import cv2

        m = np.zeros(self.g.shape, np.uint8)
        cv2.fillPoly(m, [np.round(self.g.to_px(p) * 16).astype(np.int32) for p in polys], 1,
                     lineType=cv2.LINE_8, shift=4)
        return m.astype(bool)

    def flush(self, rng) -> None:
        import cv2

        img, n = self.g.img, self.noise
        for mat in ("sidewalk", "asphalt", "driveway"):
            if self.polys.get(mat):
                m = self._mask(self.polys.pop(mat))
                color, amp = self.COLORS[mat]
                img[m] = np.asarray(color, np.float32) * (1 + amp * n[m, None])
            if mat == "asphalt" and self.lines:
                m = np.zeros(self.g.shape, np.uint8)
                for pts, width in self.lines:
                    cv2.polylines(m, [np.round(self.g.to_px(pts) * 16).astype(np.int32)], False, 1,
                                  thickness=max(1, int(round(width / self.g.res))), lineType=cv2.LINE_8, shift=4)
                img[m.astype(bool)] = LANE
                self.lines = []
            if mat == "sidewalk" and self.lawns:
                for poly, color in self.lawns:
                    self._fill_window(poly, color, 0.18)
                self.lawns = []

    def _fill_window(self, poly, color, amp) -> None:
        """Fill one polygon (K, 2) world metres, rasterised in its bounding window only."""
        import cv2

        px = self.g.to_px(poly)
        h, w = self.g.shape
        c0, r0 = np.clip(np.floor(px.min(0)).astype(int) - 1, 0, (w, h))
        c1, r1 = np.clip(np.ceil(px.max(0)).astype(int) + 2, 0, (w, h))
        if c1 <= c0 or r1 <= r0:
            return
        m = np.zeros((r1 - r0, c1 - c0), np.uint8)
        cv2.fillPoly(m, [np.round((px - (c0, r0)) * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
        m = m.astype(bool)
        win, nw = self.g.img[r0:r1, c0:c1], self.noise[r0:r1, c0:c1]
        win[m] = np.asarray(color, np.float32) * (1 + amp * nw[m, None])


class _LotMaker:
    """Residential lots along a street side (and round a turning circle): lot edges at
    ``lot_width`` steps along the street, each lot the ribbon ``front`` .. ``front +
    depth`` metres off the centre line, placed where the occupancy raster is free, with
    a lawn, a house facing the street, a driveway (a garage, a parked car), garden trees
    and a hedge, or a small park.  Everything is posed in the street's frame at its own
    arc length, so houses and driveways square up to a curved street."""

    def __init__(self, b: "_Builder", nb, rng, occ: _Occupancy, paint: _Painter):
        self.b, self.nb, self.rng, self.occ, self.paint = b, nb, rng, occ, paint
        self.count = 0
        self.step = np.inf if b.terrain is None else b.cell

    def along(self, name: str, st: _Street, s_lo: float, s_hi: float, side: int, front: float,
              min_width: float | None = None) -> None:
        nb, rng = self.nb, self.rng
        if s_hi - s_lo < nb.lot_width[0] * 0.6:
            return
        edges = [s_lo]
        while edges[-1] < s_hi:
            _, _, kap = st.pose([edges[-1]])
            stretch = max(0.2, 1.0 - side * float(kap[0]) * front)  # front-edge metres per centre-line metre
            edges.append(edges[-1] + max(rng.uniform(*nb.lot_width), min_width or 0.0) / stretch)
        edges[-1] = s_hi
        if len(edges) > 2 and edges[-1] - edges[-2] < nb.lot_width[0] * 0.6:
            edges.pop(-2)
        prev = 0
        for i, (a0, a1) in enumerate(zip(edges[:-1], edges[1:])):
            depth = rng.uniform(*LOT_DEPTH)
            s = st.stations(a0, a1, self.step, 2.0)
            xy, hd, kap = st.pose(s)
            n = side * _left(hd)
            inner = side * kap  # > 0: the centre of curvature lies on the lot's side
            if (inner > 0).any():
                depth = min(depth, 0.8 / float(inner.max()) - front)
            placed = None
            for f in (1.0, 0.85, 0.7, 0.55, 0.4):
                d = depth * f
                if d < 10.0:
                    break
                if not self.occ.inside(_outline(xy + front * n, xy + (front + d) * n)):
                    continue
                full = self.occ.labels(_outline(xy + front * n, xy + (front + d) * n))
                shrunk = self.occ.labels(_outline(xy + (front + 1.0) * n, xy + (front + d) * n))
                if (full.size and not np.any((full > 0) & (full != prev)) and not np.any(full < -1)
                        and not np.any(shrunk == -1)):
                    placed = d
                    break
            if placed is None:
                prev = 0
                continue
            self.count += 1
            lid = prev = self.count
            self.occ.claim(_outline(xy + front * n, xy + (front + placed) * n), lid)
            self._lot(f"{name}_lot_{i}", lid, st, a0, a1, side, front, placed, xy, hd)

    def _frame(self, st: _Street, s: float, side: int):
        """(point on the centre line (2,), heading, unit normal into the lot (2,)) at arc s."""
        xy, hd, _ = st.pose([s])
        return xy[0], float(hd[0]), side * _left(hd[0])

    def _lot(self, lname, lid, st, a0, a1, side, front, d, xy, hd) -> None:
        b, nb, rng, occ = self.b, self.nb, self.rng, self.occ
        lf = side * _left(hd)
        offs = side * _lattice(front, front + d, b.cell if b.terrain is not None else np.inf)
        self.paint.lawn(_outline(xy + front * lf, xy + (front + d) * lf), GRASS[int(rng.integers(len(GRASS)))])
        b.add_ground(f"{lname}_lawn", "vegetation", _ribbon(b, xy, hd, offs, LAWN_DZ), "lawn")
        fp = xy + front * lf
        width = float(np.linalg.norm(np.diff(fp, axis=0), axis=1).sum())
        scale = (a1 - a0) / width  # centre-line metres per front-edge metre

        def at(a, bb):  # lot frame: a along the front edge from a0, bb into the lot from it
            p, _, nn = self._frame(st, a0 + a * scale, side)
            return p + (front + bb) * nn

        house_lab, drive_lab = -(4 * lid + 10), -(4 * lid + 11)
        if rng.uniform() < nb.park_fraction:  # a pocket park
            for k in range(max(1, int(width * d / 90))):
                t = at(rng.uniform(1.5, width - 1.5), rng.uniform(1.5, d - 1.5))
                if occ.only(_box(t, 0.0, 1.2, 1.2), lid):
                    _tree(b, f"{lname}_park_tree_{k}", rng, t[0], t[1], LAWN_DZ, 1.2)
            return
        setback = rng.uniform(4.0, 7.0)
        hl = min(rng.uniform(*nb.house_footprint), width - 5.0)
        hdp = min(rng.uniform(*nb.house_footprint), d - setback - 2.0)
        if hl < 4 or hdp < 4:
            return
        ha = 1.0 + rng.uniform(0, max(0.0, width - hl - 5.0))
        wall_h = rng.uniform(*nb.house_height)
        roof = "gable" if rng.uniform() < 0.6 else "hip"
        if tuple(nb.roof_styles) != ("gable", "hip"):
            roof = nb.roof_styles[int(b.variety.integers(len(nb.roof_styles)))]
        pieces = shapes.house(hl, hdp, wall_h, rng.uniform(1.5, 3.5), roof, int(rng.integers(10)),
                              int(rng.integers(6)))
        p, heading, nn = self._frame(st, a0 + (ha + hl / 2) * scale, side)
        centre = p + (front + setback + hdp / 2) * nn
        if not occ.only(_box(centre, heading, hl / 2 + 1.0, hdp / 2 + 1.0), lid):
            return  # a lot narrowed by the curve: lawn and nothing on it
        if b.variety is not None:
            pieces = _house_extras(b, nb, pieces, hl, hdp, setback, -float(side))
        b.add_object(f"{lname}_house", "building", b.pad(pieces, centre[0], centre[1], heading, 0.0))
        occ.claim(_box(centre, heading, hl / 2 + 0.5, hdp / 2 + 0.5), house_lab)
        da = ha + hl + 0.5
        if da + 3.2 <= width - 0.3:
            pd, hdg_d, nd = self._frame(st, a0 + (da + 1.5) * scale, side)
            dlen = setback + hdp * 0.6
            along = float(np.arctan2(nd[1], nd[0]))
            box = _box(pd + (front + (dlen + 0.3) / 2) * nd, along, (dlen - 0.3) / 2, 1.5)
            if occ.only(box, lid):
                bb = _lattice(front + 0.3, front + dlen, b.cell if b.terrain is not None else np.inf)
                mesh = _ribbon(b, pd + bb[:, None] * nd, np.full(len(bb), along),
                               _lattice(-1.5, 1.5, b.cell if b.terrain is not None else np.inf), DRIVE_DZ)
                self.paint.add("driveway", box)
                b.add_ground(f"{lname}_driveway", "background", mesh, "driveway")
                occ.claim(box, drive_lab)
                self._garage(f"{lname}_garage", lid, pd, hdg_d, nd, front, setback, hdp)
                if rng.uniform() < nb.parked_car_probability:
                    c = pd + (front + 3.2) * nd
                    _vehicle(b, f"{lname}_car", nb, rng, c[0], c[1], along + (np.pi if rng.uniform() < 0.5 else 0),
                             DRIVE_DZ)
        for k in range(int(rng.integers(nb.trees_per_lot[0], nb.trees_per_lot[1] + 1))):
            for _ in range(10):
                t = at(rng.uniform(1.5, width - 1.5), rng.uniform(1.5, d - 1.5))
                if occ.only(_box(t, 0.0, 1.5, 1.5), lid):
                    _tree(b, f"{lname}_tree_{k}", rng, t[0], t[1], LAWN_DZ)
                    break
        if rng.uniform() < nb.hedge_probability:  # along the lot's far side
            hlen = d * rng.uniform(0.4, 0.8)
            pe, _, ne = self._frame(st, a0 + (width - 0.9) * scale, side)
            c = pe + (front + d - hlen / 2 - 0.5) * ne
            hedge = shapes.shrub_row(hlen, 0.9, rng.uniform(1.0, 1.8), int(rng.integers(2)))
            along = float(np.arctan2(ne[1], ne[0]))
            if occ.only(_box(c, along, hlen / 2, 0.6), lid):
                b.add_object(f"{lname}_hedge", "vegetation", b.follow(shapes.place(hedge, c[0], c[1], along, LAWN_DZ)))

    def _garage(self, name, lid, pd, heading, nd, front, setback, hdp) -> None:
        """A detached garage at the house end of the driveway (:func:`_garage_pieces`,
        as the grid's), where it keeps off the house and the lot's edges."""
        b, nb = self.b, self.nb
        drawn = _garage_pieces(b, nb, setback, hdp)
        if drawn is None:
            return
        pieces, b0, depth = drawn
        c = pd + (front + b0 + depth / 2) * nd
        lab = self.occ.labels(_box(c, heading, 2.0, depth / 2 + 0.3))
        if lab.size and np.all((lab == lid) | (lab == -(4 * lid + 11))):
            b.add_object(name, "building", b.pad(pieces, c[0], c[1], heading, 0.0))
            self.occ.claim(_box(c, heading, 2.0, depth / 2 + 0.3), -(4 * lid + 10))
