"""The part builder every district generator draws with, and what every district
shares before and after its own layout.

A generator makes a :class:`Builder` over its map (the swatch atlas, the painted ground
map, the optional height field and building-variety generator), adds its parts through
it (ground-textured surfaces, atlas-textured objects, vehicles with their records), and
ends with :func:`finish_scene` (shadows baked into the ground, the :class:`~.model.Scene`)
and :func:`traffic_record` (the vehicle table and, when vehicles move, their
simulation).  Street grids share :func:`road_lines`, :func:`grid_segments` and
:func:`grid_blocks`; every map its bare ground and far fields (:func:`lay_ground`).

Conventions: world x east, y north, z up, metres; headings radians counter-clockwise
from +x.  Heights given to the builder are above the ground: on the flat map (no
terrain) they are world z, on terrain (docs/terrain.md) the builder drapes surfaces
over the height field and lifts objects onto it.  With no terrain every method builds
exactly the flat shapes of :mod:`.shapes`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..config import SceneConfig
from ..config.scene import fine_class_id
from ..config.traffic import VEHICLE_KINDS
from . import shapes
from .lighting import GroundBake, sun_direction
from .model import Part, Scene
from .terrain import Terrain, draped_grid, draped_slab, scene_terrain, terrain_tiles
from .textures import Atlas, GroundMap
from .traffic import Traffic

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
#: on terrain, ground parts (tiles of a rectangle) have at most 2 * TILE^2 triangles: the
#: per-pixel truths test a part's face planes, and a draped face is a plane of its own
TILE = 10


def local_box(pieces) -> tuple[np.ndarray, np.ndarray]:
    """(size (3,), centre (3,)) of the axis-aligned box of ``pieces`` in their own frame, metres."""
    v = np.concatenate([mesh.vertices for mesh, _, _ in pieces])
    lo, hi = v.min(0), v.max(0)
    return hi - lo, (hi + lo) / 2


class Builder:
    """Collects parts with instance ids and texture coordinates."""

    def __init__(self, cfg: SceneConfig, atlas: Atlas, ground: GroundMap, terrain: Terrain | None = None,
                 variety: np.random.Generator | None = None):
        self.cfg, self.atlas, self.ground = cfg, atlas, ground
        self.parts: list[Part] = []
        self.vehicles: list[dict] = []  # one record per vehicle part (see add_vehicle)
        #: the height field (None: the flat map) and the building-variety generator
        #: (None: the paper's buildings); see docs/terrain.md
        self.terrain, self.variety = terrain, variety
        self.cell = cfg.terrain.cell

    @classmethod
    def for_map(cls, cfg: SceneConfig, bounds, rng: np.random.Generator, variety: bool = False) -> "Builder":
        """A builder over the map ``bounds`` = (x_lo, y_lo, x_hi, y_hi) metres: a fresh
        atlas, a ground map of ``cfg.ground_texture_resolution``, the scene's height field
        (:func:`.terrain.scene_terrain`, None when flat) and, with ``variety``, the
        building-variety generator.  Both draw from jumped copies of ``rng``: its own
        stream, hence the layout, is that of the flat, default-building scene."""
        x_lo, y_lo, x_hi, y_hi = bounds
        ground = GroundMap(x_lo, y_lo, x_hi - x_lo, y_hi - y_lo, cfg.ground_texture_resolution)
        terrain = scene_terrain(cfg.terrain, bounds, rng)
        vr = np.random.Generator(rng.bit_generator.jumped(2)) if variety else None
        return cls(cfg, Atlas(), ground, terrain, vr)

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

    def add_vehicle(self, name: str, pieces, kind: str, x, y, heading, z, sim=None) -> None:
        """A vehicle part of ``kind`` (:data:`~swarmgen.config.traffic.VEHICLE_KINDS`) at (x, y, heading),
        ``z`` above the ground at (x, y) (level: on terrain its frame is not tilted to the
        slope), and its record for :func:`traffic_record`; ``sim`` = (lane, arc length)
        when it drives."""
        size, centre = local_box(pieces)
        z = self.z(x, y, z)
        self.add_object(name, "vehicle", shapes.place(pieces, x, y, heading, z), fine=kind)
        self.vehicles.append({"part": len(self.parts) - 1, "kind": kind, "size": size, "centre": centre,
                              "origin": (float(x), float(y), float(z), float(heading)), "sim": sim})


# --------------------------------------------------------------------------- the map


def lay_ground(b: Builder, bounds, bare: bool) -> None:
    """The map's bare ground (when ``bare``; class background, fine ``bare_ground``) and
    the far fields beyond it.  Flat: one quad at z = 0 and a 6 km plane 5 cm below.
    On terrain: tiles of at most 2 * TILE^2 triangles ``ground_<col>_<row>``
    TERRAIN_SINK below the field, and the fields as a frame around the map only (a
    full plane would show through the map's hollows)."""
    x_lo, y_lo, x_hi, y_hi = bounds
    far = 3000.0
    if b.terrain is None:
        if bare:
            b.add_ground("ground", "background", shapes.quad(x_lo, y_lo, x_hi, y_hi, 0.0), "bare_ground")
        b.add_object("fields", "background", [(shapes.quad(-far, -far, far, far, -0.05), "field", 0)])
        return
    if bare:
        for (c, r), tile in terrain_tiles(b.terrain, x_lo, y_lo, x_hi, y_hi, -TERRAIN_SINK, b.cell, TILE):
            b.add_ground(f"ground_{c}_{r}", "background", tile, "bare_ground")
    ring = [(-far, -far, far, y_lo), (-far, y_hi, far, far), (-far, y_lo, x_lo, y_hi), (x_hi, y_lo, far, y_hi)]
    b.add_object("fields", "background", [(shapes.quad(*r, -0.05), "field", 0) for r in ring])


def ground_tiles(b: Builder, name: str, cls: str, x0, y0, x1, y1, dz: float, fine: str) -> None:
    """A ground-textured rectangle ``dz`` above the ground: one part ``name`` (flat: a
    quad; on terrain: one draped tile when it fits in TILE x TILE cells), else parts
    ``<name>_<col>_<row>`` of at most 2 * TILE^2 triangles."""
    if b.terrain is None:
        b.add_ground(name, cls, shapes.quad(x0, y0, x1, y1, dz), fine)
        return
    tiles = terrain_tiles(b.terrain, x0, y0, x1, y1, dz, b.cell, TILE)
    for (c, r), tile in tiles:
        b.add_ground(name if len(tiles) == 1 else f"{name}_{c}_{r}", cls, tile, fine)


# --------------------------------------------------------------------------- street grids


def road_lines(lo: float, hi: float, block: float, road: float, rng: np.random.Generator,
               first: tuple[float, float] = (0.3, 0.8)) -> np.ndarray:
    """Centre lines (sorted, metres) of parallel roads ``road`` wide covering [lo, hi]:
    the first ``first`` x ``block`` in from the edge, then one more while a block of
    0.8 ``block`` still fits, blocks jittered 0.8..1.2 ``block``; none beyond ``hi`` less
    half a road (a small map may hold no road at all)."""
    lines = [lo + road / 2 + rng.uniform(*first) * block]
    while lines[-1] + road + 0.8 * block < hi - road / 2:
        lines.append(lines[-1] + road + block * rng.uniform(0.8, 1.2))
    lines = np.array(lines)
    return lines[lines <= hi - road / 2]


def grid_segments(xs, ys, bounds, road_width: float) -> list[tuple[float, float, float, float, int]]:
    """The road rectangles [(x0, y0, x1, y1, axis)] (metres; axis 0 east-west, 1
    north-south) of a street grid on the map ``bounds`` = (x_lo, y_lo, x_hi, y_hi):
    east-west roads at ``ys`` run the map's full width, north-south roads at ``xs``
    stop at them; empty rectangles dropped."""
    x_lo, y_lo, x_hi, y_hi = bounds
    rw = road_width
    segments = [(x_lo, y - rw / 2, x_hi, y + rw / 2, 0) for y in ys]
    y_cuts = np.concatenate([[y_lo], np.ravel([(y - rw / 2, y + rw / 2) for y in ys]), [y_hi]]).reshape(-1, 2)
    segments += [(x - rw / 2, ya, x + rw / 2, yb, 1) for x in xs for ya, yb in y_cuts]
    return [sg for sg in segments if sg[2] > sg[0] and sg[3] > sg[1]]


def pave(b: Builder, segments, color, noise: float, rng: np.random.Generator, z: float) -> None:
    """Paint ``segments`` (:func:`grid_segments`) in ``color`` with ``noise`` and add
    each as a road part ``road_<k>`` ``z`` above the ground."""
    for k, (x0, y0, x1, y1, _) in enumerate(segments):
        b.ground.fill_rect(x0, y0, x1, y1, color, rng, noise=noise)
        b.add_ground(f"road_{k}", "road", b.quad(x0, y0, x1, y1, z), "road")


class GridBlock(NamedTuple):
    """A block of a street grid: column ``i``, row ``j``, its ground between the
    carriageways (x0, y0)-(x1, y1) metres, and which map edges it touches."""

    i: int
    j: int
    x0: float
    y0: float
    x1: float
    y1: float
    west: bool
    south: bool
    east: bool
    north: bool

    @property
    def name(self) -> str:
        return f"block_{self.i}_{self.j}"

    @property
    def edge(self) -> bool:
        """Whether the block lies on the map's edge (beyond the outermost road)."""
        return self.west or self.south or self.east or self.north


def grid_blocks(xs, ys, bounds, road_width: float) -> list[GridBlock]:
    """The blocks between the roads at ``xs`` (north-south) and ``ys`` (east-west) and
    the map edges, column-major (i outer, j inner), each inset half a road from its
    roads (not from the map edge)."""
    x_lo, y_lo, x_hi, y_hi = bounds
    rw = road_width
    xb = np.concatenate([[x_lo], xs, [x_hi]])
    yb = np.concatenate([[y_lo], ys, [y_hi]])
    ni, nj = len(xb) - 1, len(yb) - 1
    out = []
    for i in range(ni):
        for j in range(nj):
            out.append(GridBlock(i, j, xb[i] + (rw / 2 if i > 0 else 0), yb[j] + (rw / 2 if j > 0 else 0),
                                 xb[i + 1] - (rw / 2 if i < ni - 1 else 0), yb[j + 1] - (rw / 2 if j < nj - 1 else 0),
                                 i == 0, j == 0, i == ni - 1, j == nj - 1))
    return out


# --------------------------------------------------------------------------- finishing


def traffic_record(b: Builder, make_sim, rng: np.random.Generator) -> Traffic | None:
    """The :class:`~.traffic.Traffic` of builder ``b``'s vehicles (None without any), the
    moving ones driven by ``make_sim(lanes, arcs, lengths, speeds, seed, dt, widths)``.
    The simulation seed is drawn from ``rng`` last (so it changes no other draw), and
    only when something moves; the ground is the builder's terrain, if it has one."""
    vs = b.vehicles
    if not vs:
        return None
    moving = np.array([v["sim"] is not None for v in vs])
    sim_index = np.cumsum(moving) - 1
    sim = None
    if moving.any():
        seed = int(rng.integers(2**63))
        tc = b.cfg.traffic
        mv = [v for v in vs if v["sim"] is not None]
        speed = np.random.default_rng(seed).uniform(*tc.speed_range, len(mv))
        sim = make_sim([v["sim"][0] for v in mv], [v["sim"][1] for v in mv], [v["size"][0] for v in mv],
                       speed, seed, tc.time_step, [v["size"][1] for v in mv])
    part = np.array([v["part"] for v in vs], np.int64)
    return Traffic(part_index=part,
                   instance_id=np.array([b.parts[i].instance_id for i in part], np.uint16),
                   class_id=np.array([b.parts[i].class_id for i in part], np.uint8),
                   kind=np.array([VEHICLE_KINDS.index(v["kind"]) for v in vs], np.uint8),
                   size=np.array([v["size"] for v in vs], np.float64).reshape(-1, 3),
                   centre_local=np.array([v["centre"] for v in vs], np.float64).reshape(-1, 3),
                   origin=np.array([v["origin"] for v in vs], np.float64).reshape(-1, 4),
                   moving=moving, sim_index=np.where(moving, sim_index, -1), sim=sim, ground=b.terrain)


def finish_scene(b: Builder, rng: np.random.Generator, make_sim) -> Scene:
    """The :class:`~.model.Scene` of builder ``b``: sun shadows of every object part
    (moving vehicles and the far ``fields`` plane excepted) baked into the ground map
    under the scene's condition (onto the builder's height field when it has one: the
    bake records it, so ``terrain.scene_ground`` of the scene is the field); every
    district ends with it.  The traffic (:func:`traffic_record` with ``make_sim``) is
    made after the textures are painted, so the traffic mode changes no texture draw
    (it draws the simulation seed last)."""
    condition = b.cfg.condition_spec()
    sun = sun_direction(condition.sun_azimuth, condition.sun_elevation)
    moving = {v["part"] for v in b.vehicles if v["sim"] is not None}
    casters = [p.vertices[p.faces] for i, p in enumerate(b.parts)
               if p.texture == "atlas" and p.name != "fields" and i not in moving]
    bake = GroundBake(b.ground, np.concatenate(casters), b.terrain)
    textures = {"atlas": b.atlas.image(rng), "ground": b.ground.image()}
    shadowed = {"ground": bake.shadowed(condition)}
    allv = np.concatenate([p.vertices for p in b.parts if p.name != "fields"])
    bounds = np.array([allv.min(0), allv.max(0)])
    return Scene(tuple(b.parts), textures, b.cfg.classes, condition, sun, bounds, shadowed, bake=bake,
                 traffic=traffic_record(b, make_sim, rng))


__all__ = ["FOUNDATION_DEPTH", "KIND_FINE", "TERRAIN_SINK", "TILE", "Builder", "GridBlock", "finish_scene",
           "grid_blocks", "grid_segments", "ground_tiles", "lay_ground", "local_box", "pave", "road_lines",
           "traffic_record"]
