"""The organic street layout of the ``neighborhood`` generator (``streets: organic``,
docs/districts.md): the grid's road lines grown into curved streets, T-junctions and
cul-de-sacs (:func:`.roads.organic_network`), laid by :func:`organic_streets`.

Carriageways, sidewalks with kerbs, crossing squares and turning circles are strips
along the exact centre lines (:mod:`.ribbons`); residential lots and houses stand along
the curves, squared up to the street at their own arc length (the suburb's houses,
garages and variety, :mod:`.suburb`), kept apart by an occupancy raster; traffic drives
the curved lanes (:func:`.roads.path_graph`, :class:`.roads.LaneSim`).  World x east,
y north, z up, metres; heights above the ground (:class:`.builder.Builder`).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..config import SceneConfig
from . import shapes
from .builder import Builder, road_lines
from .lanes import Piece, RoadGraph
from .props import add_tree, lane_traffic, park_vehicle
from .ribbons import (
    box_corners,
    concat,
    grid_faces,
    lattice,
    left_of,
    mesh_up,
    outline,
    raised_rect,
    raised_ribbon,
    ribbon,
    walls,
)
from .roads import Path, organic_network, path_graph
from .suburb import ASPHALT, DRIVE_DZ, DRIVEWAY, GRASS, LANE, LAWN_DZ, SIDEWALK, Z_ROAD, garage_pieces, house_extras
from .textures import GroundMap, value_noise

#: radius of a cul-de-sac's turning circle (asphalt), metres: a U-turning truck (its box
#: swings ~6 m from the node centre on a 9 m road) stays well inside
BULB_RADIUS = 12.0
#: road and sidewalk parts are cut into pieces at most this long along the street (m)
STREET_CHUNK = 40.0
#: depth range of a lot along a curved street, metres (shrunk where the space ends)
LOT_DEPTH = (22.0, 28.0)
#: metres per cell of the occupancy raster that keeps lots, houses and trees apart
OCC_RES = 0.5


class _Occupancy:
    """A raster over the map (``OCC_RES`` m cells) of what owns the ground: 0 free, -1 a
    street (carriageway, sidewalk, turning circle), k > 0 lot k, -k - 1 the buildings,
    driveways and hedges of lot k.  Polygons (K, 2) world metres are rasterised with
    OpenCV (every cell whose centre is inside, plus the boundary)."""

    def __init__(self, x0, y0, x1, y1):
        self.x0, self.y0, self.x1, self.y1 = x0, y0, x1, y1
        self.lab = np.zeros((int(np.ceil((y1 - y0) / OCC_RES)), int(np.ceil((x1 - x0) / OCC_RES))), np.int32)

    def _window(self, poly):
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


class _Street:
    """A road's centre line as a driving piece (exact poses at any arc length)."""

    def __init__(self, path):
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
                s.extend(lattice(lo, hi, arc_step if seg.kind == "arc" else line_step))
            a += seg.length
        return np.unique(np.round(np.asarray(s), 6))


def organic_streets(b: Builder, cfg: SceneConfig, rng: np.random.Generator, bounds) -> RoadGraph | None:
    """Lay the organic street network (roads.organic_network), its lots, houses, trees
    and traffic on builder ``b`` over the map ``bounds`` (x0, y0, x1, y1) metres; returns
    the road graph (:class:`.lanes.RoadGraph` of :func:`.roads.path_graph`; None
    without streets)."""
    nb = cfg.neighborhood
    x_lo, y_lo, x_hi, y_hi = bounds
    rw, sw, kerb = nb.road_width, nb.sidewalk_width, nb.kerb_height
    h = rw / 2
    flat = b.terrain is None
    line_step = np.inf if flat else b.cell
    xs = road_lines(x_lo, x_hi, nb.block[0], rw, rng)
    ys = road_lines(y_lo, y_hi, nb.block[1], rw, rng)
    # a turning circle on the outermost lines stays on the map: lines nearer its edge move in
    room = BULB_RADIUS + sw + 1.0
    xs, ys = (_inside_lines(v, lo + room, hi - room, nb.lot_width[0] + rw) for v, lo, hi in
              ((xs, x_lo, x_hi), (ys, y_lo, y_hi)))
    net = organic_network(xs, ys, rw, rng, bulb=BULB_RADIUS)
    occ = _Occupancy(x_lo, y_lo, x_hi, y_hi)
    noise = value_noise(b.ground.shape, rng, octaves=(8, 32, 128))
    paint = _Painter(b.ground, noise)
    a_bulb = float(np.sqrt(BULB_RADIUS ** 2 - h ** 2))  # a dead end's strip ends this far from its node
    across = lattice(-h, h, b.cell if not flat else np.inf)  # cross offsets of a carriageway's vertices
    side_off = lattice(h, h + sw, b.cell if not flat else np.inf)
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
            b.add_ground(f"road_{k}_{c}", "road", ribbon(b, xy, hd, across, Z_ROAD), "road")
            lo_w, hi_w = max(c0, w0), min(c1, w1)
            if hi_w - lo_w < 0.05:
                continue
            s = np.unique(np.concatenate([[lo_w, hi_w], s[(s > lo_w) & (s < hi_w)]]))
            xy, hd, _ = st.pose(s)
            pieces = [raised_ribbon(b, xy, hd, side_off, kerb), raised_ribbon(b, xy, hd, -side_off[::-1], kerb)]
            b.add_ground(f"sidewalk_{k}_{c}", "road", concat(pieces), "sidewalk", side="kerb")
        s = st.stations(t0, st.length - t1, 4.0, 1.0)
        xy, hd, _ = st.pose(s)
        lf = left_of(hd)
        paint.add("sidewalk", outline(xy + (h + sw) * lf, xy - (h + sw) * lf))
        paint.add("asphalt", outline(xy + h * lf, xy - h * lf))
        occ.claim(outline(xy + (h + sw) * lf, xy - (h + sw) * lf), -1)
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
            circle = c + (BULB_RADIUS + sw) * left_of(np.linspace(0, 2 * np.pi, 73))
            paint.add("sidewalk", circle)
            paint.add("asphalt", disc_poly)
            occ.claim(circle, -1)
            continue
        sx = np.array([c[0] - h, c[0] + h]) if flat else lattice(c[0] - h, c[0] + h, b.cell)
        sq = ribbon(b, np.column_stack([sx, np.full(len(sx), c[1])]), np.zeros(len(sx)), across, Z_ROAD)
        b.add_ground(f"road_{name}", "road", sq, "road")
        rects = [(c[0] + qx * h, c[1] + qy * h, c[0] + qx * (h + sw), c[1] + qy * (h + sw))
                 for qx in (-1, 1) for qy in (-1, 1)]
        for d in AXIS_DIRS:
            if not any(np.allclose(d, e) for e in dirs):
                lo, hi = c + h * d - h * np.abs(d[::-1]), c + (h + sw) * d + h * np.abs(d[::-1])
                rects.append((lo[0], lo[1], hi[0], hi[1]))
        b.add_ground(f"{name}_sidewalk", "road", concat([raised_rect(b, *r, kerb) for r in rects]), "sidewalk",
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
                    p = xy[0] + side * (h + sw / 2) * left_of(hd[0])
                    add_tree(b, f"street_{k}_street_tree_{j}", rng, p[0], p[1], kerb, 0.8)
                    j += 1
    free = float((occ.lab == 0).mean()) * (x_hi - x_lo) * (y_hi - y_lo)
    j = 0
    for _ in range(rng.poisson(free / 900.0)):
        x, y = rng.uniform(x_lo + 2, x_hi - 2), rng.uniform(y_lo + 2, y_hi - 2)
        if occ.only(box_corners(np.array([x, y]), 0.0, 4.0, 4.0), 0):
            add_tree(b, f"copse_tree_{j}", rng, x, y, 0.0)
            j += 1

    # --- traffic in the lanes of the curved streets (the same draws in every mode)
    if not net.roads:
        return None
    graph = path_graph(net.nodes, net.roads, rw)
    lane_traffic(b, graph, range(len(graph.lanes)), nb.cars_per_road_km / 2, rng, cfg.traffic.mode,
                 Z_ROAD, nb.truck_fraction)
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


def _turning_circle(b: Builder, c, d_in, h, sw, kerb, across):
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
    xd, yd = np.asarray(d_in, float), left_of(base)
    chord = c - a * xd + across[::-1][1:-1, None] * yd  # from +h to -h, inner points only
    boundary = np.concatenate([arc, chord])
    rings = lattice(0.0, 1.0, b.cell / R) if b.terrain is not None else np.array([0.0, 1.0])
    K = len(boundary)
    pts = [np.asarray(c, float)[None]] + [c + t * (boundary - c) for t in rings[1:]]
    v = np.concatenate(pts)
    j = np.arange(K)
    faces = [np.stack([np.zeros(K, int), 1 + j, 1 + (j + 1) % K], 1)]
    for r in range(1, len(rings) - 1):
        o0, o1 = 1 + (r - 1) * K, 1 + r * K
        j1 = (j + 1) % K
        faces += [np.stack([o0 + j, o1 + j, o1 + j1], 1), np.stack([o0 + j, o1 + j1, o0 + j1], 1)]
    disc = mesh_up(np.column_stack([v, b.heights(v, Z_ROAD)]), np.concatenate(faces))
    # sidewalk ring: inner edge on the circle up to the chord, outer edge likewise
    phi_o = float(np.arccos(-a / (R + sw)))
    t = np.linspace(-1.0, 1.0, n + 1)
    inner = c + R * np.stack([np.cos(base + t * phi_i), np.sin(base + t * phi_i)], 1)
    outer = c + (R + sw) * np.stack([np.cos(base + t * phi_o), np.sin(base + t * phi_o)], 1)
    bottom = 0.0 if b.terrain is None else -0.3
    rows = lattice(0.0, 1.0, b.cell / sw) if b.terrain is not None and sw > b.cell else np.array([0.0, 1.0])
    grid = np.concatenate([inner + f * (outer - inner) for f in rows])  # row-major: rows x (n + 1)
    top = mesh_up(np.column_stack([grid, b.heights(grid, kerb)]), grid_faces(len(rows), n + 1))
    out_i = (c - inner) / R  # the inner side faces the centre
    out_o = (outer - c) / (R + sw)
    ends = []
    for i in (0, -1):  # both ends lie on the chord and face back along the road
        ends.append(walls(b, np.array([inner[i], outer[i]]), np.tile(-xd, (2, 1)), kerb, bottom))
    ring = concat([top, walls(b, inner, out_i, kerb, bottom), walls(b, outer, out_o, kerb, bottom)] + ends)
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
        m = np.zeros(self.g.shape, np.uint8)
        cv2.fillPoly(m, [np.round(self.g.to_px(p) * 16).astype(np.int32) for p in polys], 1,
                     lineType=cv2.LINE_8, shift=4)
        return m.astype(bool)

    def flush(self, rng) -> None:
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

    def __init__(self, b: Builder, nb, rng, occ: _Occupancy, paint: _Painter):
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
            n = side * left_of(hd)
            inner = side * kap  # > 0: the centre of curvature lies on the lot's side
            if (inner > 0).any():
                depth = min(depth, 0.8 / float(inner.max()) - front)
            placed = None
            for f in (1.0, 0.85, 0.7, 0.55, 0.4):
                d = depth * f
                if d < 10.0:
                    break
                if not self.occ.inside(outline(xy + front * n, xy + (front + d) * n)):
                    continue
                full = self.occ.labels(outline(xy + front * n, xy + (front + d) * n))
                shrunk = self.occ.labels(outline(xy + (front + 1.0) * n, xy + (front + d) * n))
                if (full.size and not np.any((full > 0) & (full != prev)) and not np.any(full < -1)
                        and not np.any(shrunk == -1)):
                    placed = d
                    break
            if placed is None:
                prev = 0
                continue
            self.count += 1
            lid = prev = self.count
            self.occ.claim(outline(xy + front * n, xy + (front + placed) * n), lid)
            self._lot(f"{name}_lot_{i}", lid, st, a0, a1, side, front, placed, xy, hd)

    def _frame(self, st: _Street, s: float, side: int):
        """(point on the centre line (2,), heading, unit normal into the lot (2,)) at arc s."""
        xy, hd, _ = st.pose([s])
        return xy[0], float(hd[0]), side * left_of(hd[0])

    def _lot(self, lname, lid, st, a0, a1, side, front, d, xy, hd) -> None:
        b, nb, rng, occ = self.b, self.nb, self.rng, self.occ
        lf = side * left_of(hd)
        offs = side * lattice(front, front + d, b.cell if b.terrain is not None else np.inf)
        self.paint.lawn(outline(xy + front * lf, xy + (front + d) * lf), GRASS[int(rng.integers(len(GRASS)))])
        b.add_ground(f"{lname}_lawn", "vegetation", ribbon(b, xy, hd, offs, LAWN_DZ), "lawn")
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
                if occ.only(box_corners(t, 0.0, 1.2, 1.2), lid):
                    add_tree(b, f"{lname}_park_tree_{k}", rng, t[0], t[1], LAWN_DZ, 1.2)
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
        if not occ.only(box_corners(centre, heading, hl / 2 + 1.0, hdp / 2 + 1.0), lid):
            return  # a lot narrowed by the curve: lawn and nothing on it
        if b.variety is not None:
            pieces = house_extras(b, nb, pieces, hl, hdp, setback, -float(side))
        b.add_object(f"{lname}_house", "building", b.pad(pieces, centre[0], centre[1], heading, 0.0))
        occ.claim(box_corners(centre, heading, hl / 2 + 0.5, hdp / 2 + 0.5), house_lab)
        da = ha + hl + 0.5
        if da + 3.2 <= width - 0.3:
            pd, hdg_d, nd = self._frame(st, a0 + (da + 1.5) * scale, side)
            dlen = setback + hdp * 0.6
            along = float(np.arctan2(nd[1], nd[0]))
            box = box_corners(pd + (front + (dlen + 0.3) / 2) * nd, along, (dlen - 0.3) / 2, 1.5)
            if occ.only(box, lid):
                bb = lattice(front + 0.3, front + dlen, b.cell if b.terrain is not None else np.inf)
                mesh = ribbon(b, pd + bb[:, None] * nd, np.full(len(bb), along),
                               lattice(-1.5, 1.5, b.cell if b.terrain is not None else np.inf), DRIVE_DZ)
                self.paint.add("driveway", box)
                b.add_ground(f"{lname}_driveway", "background", mesh, "driveway")
                occ.claim(box, drive_lab)
                self._garage(f"{lname}_garage", lid, pd, hdg_d, nd, front, setback, hdp)
                if rng.uniform() < nb.parked_car_probability:
                    c = pd + (front + 3.2) * nd
                    park_vehicle(b, f"{lname}_car", nb.truck_fraction, rng, c[0], c[1],
                                 along + (np.pi if rng.uniform() < 0.5 else 0), DRIVE_DZ)
        for k in range(int(rng.integers(nb.trees_per_lot[0], nb.trees_per_lot[1] + 1))):
            for _ in range(10):
                t = at(rng.uniform(1.5, width - 1.5), rng.uniform(1.5, d - 1.5))
                if occ.only(box_corners(t, 0.0, 1.5, 1.5), lid):
                    add_tree(b, f"{lname}_tree_{k}", rng, t[0], t[1], LAWN_DZ)
                    break
        if rng.uniform() < nb.hedge_probability:  # along the lot's far side
            hlen = d * rng.uniform(0.4, 0.8)
            pe, _, ne = self._frame(st, a0 + (width - 0.9) * scale, side)
            c = pe + (front + d - hlen / 2 - 0.5) * ne
            hedge = shapes.shrub_row(hlen, 0.9, rng.uniform(1.0, 1.8), int(rng.integers(2)))
            along = float(np.arctan2(ne[1], ne[0]))
            if occ.only(box_corners(c, along, hlen / 2, 0.6), lid):
                b.add_object(f"{lname}_hedge", "vegetation", b.follow(shapes.place(hedge, c[0], c[1], along, LAWN_DZ)))

    def _garage(self, name, lid, pd, heading, nd, front, setback, hdp) -> None:
        """A detached garage at the house end of the driveway (:func:`garage_pieces`,
        as the grid's), where it keeps off the house and the lot's edges."""
        b, nb = self.b, self.nb
        drawn = garage_pieces(b, nb, setback, hdp)
        if drawn is None:
            return
        pieces, b0, depth = drawn
        c = pd + (front + b0 + depth / 2) * nd
        lab = self.occ.labels(box_corners(c, heading, 2.0, depth / 2 + 0.3))
        if lab.size and np.all((lab == lid) | (lab == -(4 * lid + 11))):
            b.add_object(name, "building", b.pad(pieces, c[0], c[1], heading, 0.0))
            self.occ.claim(box_corners(c, heading, 2.0, depth / 2 + 0.3), -(4 * lid + 10))


__all__ = ["BULB_RADIUS", "LOT_DEPTH", "OCC_RES", "STREET_CHUNK", "organic_streets"]
