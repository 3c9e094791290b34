"""Road networks for the ``downtown``, ``mixed`` and ``rural`` districts and the organic
streets, on the traffic machinery of :mod:`.lanes` and :mod:`.traffic` (lanes and
connectors as :class:`~.lanes.Piece`, driven by :class:`~.traffic.TrafficSim`).

Conventions as in :mod:`.traffic`: world x east, y north, metres, headings radians
counter-clockwise from +x; traffic drives on the right.

Two builders:

* :func:`multilane_grid_graph`: a grid of streets with ``n`` driving lanes per
  direction (lane ``k`` = 0 next to the centre line, ``n - 1`` next to the kerb, centre
  line offset ``(k + 1/2) * lane_width``).  A lane keeps its index through crossings:
  every lane goes straight, the kerb lane also turns right and the centre lane also
  turns left (one lane: both); where none of those exits exists (map corners) any
  non-reverse exit of the same index, else a U-turn.  A crossing's movements then
  differ by lane as well as direction, so :class:`LaneSim` uses the conflict matrix
  of :func:`multilane_conflict_matrix` (movement id ``16 k + 4 in + out``).
* :func:`path_graph`: roads given as centre-line paths of line and arc segments
  (:class:`Path`) between nodes where they meet axis-aligned: curved two-lane roads
  whose lanes are the exact offset arcs (no polyline approximation), with the
  two-lane crossing geometry of :func:`.lanes.box_connector`; driven by :class:`LaneSim`
  with one lane of half the road width per direction.

Both grow every crossing's box by :data:`SETBACK` along its streets (lanes stop that
far back): the simulation moves a vehicle as a rigid box centred on its path, so in a
tight turn (a right turn's radius is a quarter of a 7 m road) a truck's ends swing a
metre or two off its path, into the next lane or the oncoming one, where other
vehicles wait at the stop line of a plain box; with the setback the swing stays
inside the box, whose conflict matrix (:func:`multilane_conflict_matrix`, over the
extended connectors) then keeps everyone else out.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from .lanes import A_LAT, Piece, RoadGraph, Segment, arc_segment, box_connector, line_segment, right_of, segment_pose
from .traffic import CLEARANCE, TrafficSim

AXES = tuple(np.array(a, float) for a in ((1, 0), (0, 1), (-1, 0), (0, -1)))


# --------------------------------------------------------------------------- multi-lane grid


def _turn_kind(d: np.ndarray, d2: np.ndarray) -> str:
    if np.dot(d, d2) > 0.5:
        return "straight"
    if np.dot(d, d2) < -0.5:
        return "uturn"
    return "right" if d[0] * d2[1] - d[1] * d2[0] < 0 else "left"


#: how far a crossing's box reaches beyond the crossing square on every street (m):
#: lanes stop (and connectors start) this far back, so that a vehicle turning inside
#: the box (its rigid body swinging off its path, trucks up to ~10 m) never reaches a
#: lane where others wait or queue.  More than half the longest vehicle.
SETBACK = 5.5


def crossing_connector(c: np.ndarray, h: float, o: float, d: np.ndarray, d2: np.ndarray, node: int,
                       setback: float = SETBACK) -> Piece:
    """The connector of a multi-lane crossing centred at ``c`` (street half width ``h``,
    lane offset ``o``) from direction ``d`` into ``d2``: ``setback`` metres straight, the
    two-lane connector geometry of :func:`.lanes.box_connector` ( a straight, a right
    turn of radius h - o, a left turn of radius h + o, or a U-turn), ``setback`` metres
    straight."""
    conn = box_connector(c, h, o, d, d2, node)
    (end,), _, _ = conn.pose(np.array([conn.length]))
    entry = c - h * d + o * right_of(d)
    segs = (line_segment(entry - setback * d, d, setback),) + conn.segments + (line_segment(end, d2, setback),)
    return dataclasses.replace(conn, segments=segs, length=conn.length + 2 * setback)


def multilane_grid_graph(xs: np.ndarray, ys: np.ndarray, bounds: tuple[float, float, float, float],
                         lane_width: float, lanes: int, setback: float = SETBACK) -> RoadGraph:
    """Road graph of east-west streets at ``ys`` and north-south streets at ``xs``
    (centre lines, metres; both sorted) on the map ``bounds`` = (x_lo, y_lo, x_hi, y_hi),
    each street ``2 * lanes * lane_width`` wide with ``lanes`` lanes per direction.

    As :func:`~.lanes.build_road_graph`, the stubs beyond the last crossing are not
    driven.  A crossing's box is its square grown by ``setback`` on every street
    (:func:`crossing_connector`).  ``RoadGraph.road_width`` is the carriageway width;
    each lane piece's ``move`` holds its lane index (connectors: ``16 k + 4 in + out``)."""
    rw = 2 * lanes * lane_width
    h = rw / 2
    hb = h + setback  # half length of a box along its streets
    offsets = [(k + 0.5) * lane_width for k in range(lanes)]
    xs, ys = np.sort(np.asarray(xs, float)), np.sort(np.asarray(ys, float))
    centres = [(float(x), float(y)) for y in ys for x in xs]  # node ix + iy * len(xs)

    def node(ix, iy):
        return ix + iy * len(xs)

    pieces: list[Piece] = []
    lane_from, lane_dir, lane_k = [], [], []
    roads = [(0, iy, float(y), xs) for iy, y in enumerate(ys)] + [(1, ix, float(x), ys) for ix, x in enumerate(xs)]
    for axis, fixed, c, cuts in roads:
        along = AXES[0] if axis == 0 else AXES[1]
        for i in range(len(cuts) - 1):
            a0, a1 = float(cuts[i]), float(cuts[i + 1])
            length = a1 - a0 - 2 * hb
            if length <= 0:
                continue
            n0 = node(i, fixed) if axis == 0 else node(fixed, i)
            n1 = node(i + 1, fixed) if axis == 0 else node(fixed, i + 1)
            for d, start_a, nf, nt in ((along, a0 + hb, n0, n1), (-along, a1 - hb, n1, n0)):
                base = np.array([start_a, c]) if axis == 0 else np.array([c, start_a])
                for k, o in enumerate(offsets):
                    start = base + o * right_of(d)
                    pieces.append(Piece((line_segment(start, d, length),), float(length), lane=len(pieces), node=nt,
                                        move=k))
                    lane_from.append(nf)
                    lane_dir.append(d)
                    lane_k.append(k)
    g = RoadGraph(rw, np.array(centres, np.float64).reshape(-1, 2), pieces, np.array(lane_from, np.int64))
    out_of: dict[tuple[int, int], list[int]] = {}
    for j in range(len(pieces)):
        out_of.setdefault((int(lane_from[j]), lane_k[j]), []).append(j)
    for i, lane in enumerate(pieces):
        k, n = lane_k[i], lane.node
        outs = out_of.get((n, k), [])
        kinds = {j: _turn_kind(lane_dir[i], lane_dir[j]) for j in outs}
        allowed = {"straight"} | ({"right"} if k == lanes - 1 else set()) | ({"left"} if k == 0 else set())
        choice = ([j for j in outs if kinds[j] in allowed] or [j for j in outs if kinds[j] != "uturn"]
                  or [j for j in outs if kinds[j] == "uturn"])
        g.exits[i] = sorted(choice)
        for j in g.exits[i]:
            c = crossing_connector(g.node_centre[n], h, offsets[k], lane_dir[i], lane_dir[j], n, setback)
            g.connectors[(i, j)] = dataclasses.replace(c, cid=len(g.connectors), move=16 * k + c.move)
    return g


def swept_rectangles(lane_width: float, lanes: int, length: float, width: float, moves=None,
                     step: float = 0.25, setback: float = SETBACK) -> dict[int, np.ndarray]:
    """Movement id ``16 k + 4 in + out`` -> (n, 4, 2) corners of the footprints (``length``
    x ``width`` metres) of a vehicle making it through a crossing of
    :func:`multilane_grid_graph` centred at the origin, every ``step`` metres from the
    front touching the box to the rear leaving it (as :func:`~.lanes.conflict_matrix`).
    ``moves`` limits them to the ids given."""
    h = lanes * lane_width
    boxes = {}
    for k in range(lanes):
        o = (k + 0.5) * lane_width
        for a in range(4):
            for b in range(4):
                if moves is not None and 16 * k + 4 * a + b not in moves:
                    continue
                conn = crossing_connector(np.zeros(2), h, o, AXES[a], AXES[b], -1, setback)
                u = np.arange(-length / 2, conn.length + length / 2 + step, step)
                xy, hd, _ = conn.pose(np.clip(u, 0.0, conn.length))
                before, after = u < 0, u > conn.length
                xy[before] += u[before, None] * AXES[a]
                xy[after] += (u[after] - conn.length)[:, None] * AXES[b]
                c, s_ = np.cos(hd), np.sin(hd)
                ax, ay = np.stack([c, s_], -1) * length / 2, np.stack([-s_, c], -1) * width / 2
                boxes[16 * k + 4 * a + b] = np.stack([xy + ax + ay, xy + ax - ay, xy - ax - ay, xy - ax + ay], 1)
    return boxes


def multilane_conflict_matrix(lane_width: float, lanes: int, length: float, width: float,
                              moves=None, step: float = 0.25, res: float = 0.05,
                              setback: float = SETBACK) -> np.ndarray:
    """(16 lanes, 16 lanes) bool: connector movements ``16 k + 4 in + out`` of one crossing
    of :func:`multilane_grid_graph` whose swept areas (:func:`swept_rectangles`) may
    intersect, for vehicles up to ``length`` x ``width`` metres; ``moves`` (ids) limits
    the work to the movements that occur (the others' rows stay False).

    Conservative by construction: each swept area is rasterised (OpenCV, every pixel a
    rectangle touches, ``res`` metres per pixel) and grown by one pixel, and two
    movements conflict when their masks share a pixel, so every pair whose rectangles
    intersect (the separating-axes test of :func:`~.lanes.conflict_matrix`) is marked,
    plus pairs closer than ~2 ``res``.  (Rasters are ~10x faster than pairwise
    separating axes for the ~30 movements of a two-lane-per-direction crossing.)"""
    boxes = swept_rectangles(lane_width, lanes, length, width, moves, step, setback)
    n = 16 * lanes
    C = np.zeros((n, n), bool)
    if not boxes:
        return C
    ids = sorted(boxes)
    lo = np.min([boxes[m].reshape(-1, 2).min(0) for m in ids], axis=0) - 4 * res
    hi = np.max([boxes[m].reshape(-1, 2).max(0) for m in ids], axis=0) + 4 * res
    shape = tuple(int(v) for v in np.ceil((hi - lo) / res)[::-1])  # rows (y), cols (x)
    kernel = np.ones((3, 3), np.uint8)
    masks = []
    for m in ids:
        img = np.zeros(shape, np.uint8)
        px = np.round((boxes[m] - lo) / res * 16).astype(np.int32)
        for rect in px:
            cv2.fillConvexPoly(img, rect, 1, lineType=cv2.LINE_8, shift=4)
        masks.append(np.packbits(cv2.dilate(img, kernel).astype(bool)))
    M = np.stack(masks)  # (n_moves, bytes)
    for i, m1 in enumerate(ids):
        hit = np.any(M[i:] & M[i], axis=1)
        for j in np.flatnonzero(hit):
            C[m1, ids[i + j]] = C[ids[i + j], m1] = True
    return C


class LaneSim(TrafficSim):
    """:class:`~.traffic.TrafficSim` on a :func:`multilane_grid_graph`: the same model,
    with the crossings' conflict matrix over lane-indexed movements
    (:func:`multilane_conflict_matrix`) in place of the two-lane one."""

    def __init__(self, graph: RoadGraph, lane_width: float, lanes: int, lane, s0, length, speed, seed: int,
                 dt: float = 0.1, width=None):
        super().__init__(graph, lane, s0, length, speed, seed, dt, width)
        w_max = max(width) if width is not None and len(width) else 2.7
        moves = frozenset(c.move for c in graph.connectors.values())
        self._conflict = _cached_conflicts(lane_width, lanes, max(self.length, default=5.0) + 2 * CLEARANCE,
                                           w_max + 2 * CLEARANCE, moves)


@functools.lru_cache(maxsize=8)
def _cached_conflicts(lane_width, lanes, length, width, moves) -> np.ndarray:
    C = multilane_conflict_matrix(lane_width, lanes, length, width, moves)
    C.setflags(write=False)
    return C


# --------------------------------------------------------------------------- curved roads


def offset_segment(seg: Segment, o: float) -> Segment:
    """``seg`` moved ``o`` metres to the right of its direction of travel (an arc's
    radius grows by ``o`` on a left (counter-clockwise) turn, shrinks on a right one)."""
    if seg.kind == "line":
        d = np.array(seg.direction)
        p = np.array(seg.start) + o * right_of(d)
        return dataclasses.replace(seg, start=(float(p[0]), float(p[1])))
    r = seg.radius + seg.turn * o
    return dataclasses.replace(seg, radius=float(r), length=float(seg.length / seg.radius * r))


def reverse_segment(seg: Segment) -> Segment:
    """``seg`` driven the other way."""
    if seg.kind == "line":
        d = np.array(seg.direction)
        p = np.array(seg.start) + seg.length * d
        return dataclasses.replace(seg, start=(float(p[0]), float(p[1])), direction=(float(-d[0]), float(-d[1])))
    a1 = seg.angle0 + seg.turn * seg.length / seg.radius
    return dataclasses.replace(seg, angle0=float(a1), turn=-seg.turn)


@dataclass
class Path:
    """A road's centre line: tangent-continuous line and arc segments from ``start``
    heading ``heading`` (radians), built turtle-wise by :meth:`straight` and :meth:`turn`."""

    start: tuple[float, float]
    heading: float
    segments: list[Segment] = dataclasses.field(default_factory=list)

    def end(self) -> tuple[np.ndarray, float]:
        """(position (2,), heading) at the path's end."""
        if not self.segments:
            return np.array(self.start, float), self.heading
        seg = self.segments[-1]
        xy, hd, _ = segment_pose(seg, np.array([seg.length]))
        return xy[0], float(hd[0])

    def straight(self, length: float) -> "Path":
        p, hd = self.end()
        if length > 1e-9:
            self.segments.append(line_segment(p, (math.cos(hd), math.sin(hd)), length))
        return self

    def turn(self, radius: float, angle: float) -> "Path":
        """An arc of ``radius`` turning by ``angle`` radians (> 0 left, < 0 right)."""
        if abs(angle) < 1e-12:
            return self
        p, hd = self.end()
        t = 1 if angle > 0 else -1
        left = np.array([-math.sin(hd), math.cos(hd)])
        centre = p + t * radius * left
        self.segments.append(arc_segment(centre, radius, p, t, abs(angle)))
        return self

    @property
    def length(self) -> float:
        return float(sum(s.length for s in self.segments))

    def sample(self, spacing: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """(points (N, 2), headings (N,)) along the centre line, at most ``spacing`` metres
        apart on lines and arcs alike, both ends included."""
        pts, hds = [], []
        for seg in self.segments:
            n = max(1, int(math.ceil(seg.length / spacing)))
            xy, hd, _ = segment_pose(seg, np.linspace(0.0, seg.length, n + 1))
            pts.append(xy if not pts else xy[1:])
            hds.append(hd if not hds else hd[1:])
        return np.concatenate(pts), np.concatenate(hds)


def _trim(segments: list[Segment], front: float, back: float) -> list[Segment]:
    """Segments with ``front`` metres cut from the start and ``back`` from the end (both
    must fall on a line segment)."""
    segs = list(segments)
    first, last = segs[0], segs[-1]
    if front > 0:
        if first.kind != "line" or first.length <= front:
            raise ValueError("a road must leave its start node on a straight longer than the crossing box")
        d = np.array(first.direction)
        p = np.array(first.start) + front * d
        segs[0] = dataclasses.replace(first, start=(float(p[0]), float(p[1])), length=first.length - front)
    if back > 0:
        last = segs[-1]
        if last.kind != "line" or last.length <= back:
            raise ValueError("a road must reach its end node on a straight longer than the crossing box")
        segs[-1] = dataclasses.replace(last, length=last.length - back)
    return segs


def path_graph(nodes: np.ndarray, roads: list[tuple[int, int, Path]], road_width: float,
               setback: float = SETBACK) -> RoadGraph:
    """Two-lane road graph of ``roads`` = [(from node, to node, centre line)], each path
    running from the centre of one node to the centre of the other and meeting both
    along a world axis on a straight longer than ``road_width / 2 + setback``.  Lanes
    are the centre lines offset ``road_width / 4`` to the right (exact offset arcs),
    cut at the nodes' boxes (the crossing square grown by ``setback`` along every road,
    :func:`crossing_connector`); exits as in :func:`~.lanes.build_road_graph` (every
    exit but the reverse, which is taken only where nothing else leads on).  Drive it
    with :class:`LaneSim` (one lane of ``road_width / 2``), whose conflict matrix knows
    the setback."""
    h, o = road_width / 2, road_width / 4
    lanes: list[Piece] = []
    lane_from, d_in, d_out = [], [], []  # start node, unit direction at the lane's end / start
    for n0, n1, path in roads:
        fwd = _trim(path.segments, h + setback, h + setback)
        rev = [reverse_segment(s) for s in reversed(fwd)]
        for segs, nf, nt in ((fwd, n0, n1), (rev, n1, n0)):
            segs = tuple(offset_segment(s, o) for s in segs)
            vmax = min([math.sqrt(A_LAT * s.radius) for s in segs if s.kind == "arc"], default=math.inf)
            lanes.append(Piece(segs, float(sum(s.length for s in segs)), lane=len(lanes), node=nt, vmax=vmax))
            lane_from.append(nf)
            d_out.append(np.round(segs[0].direction, 9))
            d_in.append(np.round(segs[-1].direction, 9))
    for d in d_in + d_out:
        if abs(abs(d[0]) + abs(d[1]) - 1.0) > 1e-6:
            raise ValueError("path_graph: roads must meet their nodes along a world axis")
    g = RoadGraph(road_width, np.asarray(nodes, np.float64).reshape(-1, 2), lanes, np.array(lane_from, np.int64))
    out_of: dict[int, list[int]] = {}
    for j in range(len(lanes)):
        out_of.setdefault(int(lane_from[j]), []).append(j)
    for i, lane in enumerate(lanes):
        outs = out_of.get(lane.node, [])
        forward = [j for j in outs if np.dot(d_out[j], d_in[i]) > -0.5]
        g.exits[i] = sorted(forward or outs)
        for j in g.exits[i]:
            c = crossing_connector(g.node_centre[lane.node], h, o, d_in[i], d_out[j], lane.node, setback)
            g.connectors[(i, j)] = dataclasses.replace(c, cid=len(g.connectors))
    return g


# --------------------------------------------------------------------------- organic streets


@dataclass
class OrganicNetwork:
    """A street network grown from a grid (:func:`organic_network`), metres.

    nodes    : (N, 2) node centres (junctions, dead ends), world x, y
    roads    : [(from node, to node, centre line :class:`Path`)], each meeting its nodes
               along a world axis on a straight (as :func:`path_graph` needs)
    dead_end : (N,) bool, nodes where exactly one road ends (a cul-de-sac's turning circle)
    """

    nodes: np.ndarray
    roads: list
    dead_end: np.ndarray

    def directions(self, n: int) -> list[np.ndarray]:
        """Unit axis vectors (2,) of the roads leaving node ``n`` (one per road end)."""
        out = []
        for n0, n1, path in self.roads:
            if n0 == n:
                out.append(np.round(np.array([math.cos(path.heading), math.sin(path.heading)]), 9))
            if n1 == n:
                _, hd = path.end()
                out.append(np.round(-np.array([math.cos(hd), math.sin(hd)]), 9))
        return out


def organic_network(xs: np.ndarray, ys: np.ndarray, road_width: float, rng: np.random.Generator,
                    keep: float = 0.5, spur: float = 0.8, bend: float = 0.7,
                    corner_radius: tuple[float, float] = (18.0, 34.0),
                    bend_radius: tuple[float, float] = (45.0, 90.0), bulb: float = 12.0,
                    setback: float = SETBACK) -> OrganicNetwork:
    """A seeded street network grown from the grid of north-south lines at ``xs`` and
    east-west lines at ``ys`` (centre lines, metres, sorted; their crossings are the
    grid's nodes, the stubs beyond the outermost lines are dropped).

    * A random spanning tree of the grid's edges (Kruskal over a permutation drawn from
      ``rng``) keeps the network connected; each other edge stays with probability
      ``keep``.  Removed edges leave T-junctions and dead ends.
    * Each removed edge, with probability ``spur``, gets a cul-de-sac from one of its
      ends (one with two or more roads left, so it becomes a junction): 45-60 % of the
      edge long (the far node's crossing kept clear), straight or with an S-shift (two
      opposite arcs of 10-16 m), ending in a dead-end node.
    * Nodes left with two roads are dissolved: a straight-through road runs on, a
      corner becomes an arc of ``corner_radius`` (the road a single curved path).
    * Each grid leg, with probability ``bend``, gets a bend (out, back and in again:
      three arcs of ``bend_radius``, 8-22 degrees).

    Every road leaves and reaches its nodes along a world axis on a straight at least
    ``road_width / 2 + setback + 1`` long (dead ends: at least ``bulb`` + that), so
    :func:`path_graph` drives it.  Returns an :class:`OrganicNetwork`."""
    h = road_width / 2
    reserve = h + setback + 1.0  # straight kept at every node end
    xs, ys = np.sort(np.asarray(xs, float)), np.sort(np.asarray(ys, float))
    nx, ny = len(xs), len(ys)
    grid = [(i, j) for j in range(ny) for i in range(nx)]
    index = {g: k for k, g in enumerate(grid)}
    pos = {g: np.array([xs[g[0]], ys[g[1]]]) for g in grid}
    edges = [((i, j), (i + 1, j)) for j in range(ny) for i in range(nx - 1)]
    edges += [((i, j), (i, j + 1)) for j in range(ny - 1) for i in range(nx)]
    # spanning tree, then the other edges kept at random
    parent = list(range(len(grid)))

    def root(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    tree = set()
    for e in rng.permutation(len(edges)):
        a, b = root(index[edges[e][0]]), root(index[edges[e][1]])
        if a != b:
            parent[a] = b
            tree.add(int(e))
    kept = [e in tree or rng.uniform() < keep for e in range(len(edges))]
    adj: dict[tuple, list[tuple]] = {g: [] for g in grid}
    for e, (u, v) in enumerate(edges):
        if kept[e]:
            adj[u].append(v)
            adj[v].append(u)
    # cul-de-sacs into removed edges
    spurs = []  # (grid node, Path, tip xy)
    spur_count = {g: 0 for g in grid}
    for e, (u, v) in enumerate(edges):
        if kept[e]:
            continue
        p_go, p_end, frac, shift_u, R, ang, pre_u = (rng.uniform(), rng.uniform(), rng.uniform(0.45, 0.6),
                                                      rng.uniform(), rng.uniform(10.0, 16.0),
                                                      math.radians(rng.uniform(25, 40)), rng.uniform(0.3, 0.7))
        if p_go >= spur:
            continue
        a, b = (u, v) if p_end < 0.5 else (v, u)
        if len(adj[a]) + spur_count[a] < 2:
            a, b = b, a
        if len(adj[a]) + spur_count[a] < 2:
            continue
        d = pos[b] - pos[a]
        span = float(np.linalg.norm(d))
        d /= span
        length = span * frac
        # the tip's turning circle and its sidewalk keep clear of the far node's crossing
        length = min(length, span - bulb - h - 12.0)
        if length < 2 * reserve:
            continue
        path = Path((float(pos[a][0]), float(pos[a][1])), float(math.atan2(d[1], d[0])))
        adv = 2 * R * math.sin(ang)
        if shift_u < 0.6 and length >= 2 * reserve + adv + 2.0:
            first = reserve + (length - 2 * reserve - adv) * pre_u
            t = 1 if shift_u < 0.3 else -1
            path.straight(first).turn(R, t * ang).turn(R, -t * ang).straight(length - first - adv)
        else:
            path.straight(length)
        tip, _ = path.end()
        spurs.append((a, path, tip))
        spur_count[a] += 1
    deg = {g: len(adj[g]) + spur_count[g] for g in grid}

    def leg_dir(p, q):
        d = pos[q] - pos[p]
        return d / np.linalg.norm(d)

    def corner_ok(g):
        """Whether a two-road grid node can become an arc of the smallest corner radius."""
        a, b = adj[g]
        da, db = leg_dir(g, a), leg_dir(g, b)
        if np.dot(da, db) < -0.5:
            return True  # straight through
        la, lb = np.linalg.norm(pos[a] - pos[g]), np.linalg.norm(pos[b] - pos[g])
        return min(la, lb) >= corner_radius[0] + reserve + 1.0

    real = {g for g in grid if deg[g] != 2 or not corner_ok(g)}
    if not real and grid:
        real = {grid[0]}
    used = set()
    chains = []
    for g in grid:
        if g not in real:
            continue
        for nb in adj[g]:
            if frozenset((g, nb)) in used:
                continue
            chain = [g, nb]
            used.add(frozenset((g, nb)))
            while chain[-1] not in real:
                cur, prev = chain[-1], chain[-2]
                nxt = [q for q in adj[cur] if q != prev][0]
                used.add(frozenset((cur, nxt)))
                chain.append(nxt)
            chains.append(chain)
    # paths: corner radii at the dissolved corners, bends on the legs
    node_ids = {g: k for k, g in enumerate(sorted(real, key=lambda q: (q[1], q[0])))}
    nodes = [pos[g] for g in sorted(real, key=lambda q: (q[1], q[0]))]
    roads = []
    for chain in chains:
        m = len(chain) - 1
        dirs = [leg_dir(chain[k], chain[k + 1]) for k in range(m)]
        lens = [float(np.linalg.norm(pos[chain[k + 1]] - pos[chain[k]])) for k in range(m)]
        radius = [0.0] * (m + 1)  # corner radius at chain point k (0: no corner)
        for k in range(1, m):
            draw = rng.uniform(*corner_radius)
            if np.dot(dirs[k - 1], dirs[k]) < 0.5:
                radius[k] = draw
        for k in range(1, m):
            if radius[k] > 0:
                lim = []
                for leg, other in ((k - 1, k - 1), (k, k + 1)):
                    end_reserve = reserve if other in (0, m) else 0.0
                    lim.append(lens[leg] - end_reserve - 1.0 if radius[other] == 0 or other in (0, m)
                               else lens[leg] / 2 - 0.5)
                radius[k] = max(corner_radius[0] / 2, min([radius[k]] + lim))
        g0 = chain[0]
        path = Path((float(pos[g0][0]), float(pos[g0][1])), float(math.atan2(dirs[0][1], dirs[0][0])))
        for k in range(m):
            start = radius[k] if 0 < k else reserve
            end = radius[k + 1] if k + 1 < m else reserve
            if k > 0 and radius[k] == 0:
                start = 0.0
            if k + 1 < m and radius[k + 1] == 0:
                end = 0.0
            avail = lens[k] - start - end
            u, R, ang, side, where = (rng.uniform(), rng.uniform(*bend_radius), math.radians(rng.uniform(8, 22)),
                                      rng.uniform(), rng.uniform(0.3, 0.7))
            lead = lens[k] - (radius[k] if k > 0 else 0.0) - (radius[k + 1] if k + 1 < m else 0.0)
            if u < bend and avail > 12.0:
                ang = min(ang, math.asin(min(1.0, (avail - 4.0) / (4 * R))))
                if ang > math.radians(5):
                    adv = 4 * R * math.sin(ang)
                    pre = start + (avail - adv) * where - (radius[k] if k > 0 else 0.0)
                    path.straight(pre)
                    t = 1 if side < 0.5 else -1
                    path.turn(R, t * ang).turn(R, -2 * t * ang).turn(R, t * ang)
                    path.straight(lead - pre - adv)
                else:
                    path.straight(lead)
            else:
                path.straight(lead)
            if k + 1 < m and radius[k + 1] > 0:
                cross = dirs[k][0] * dirs[k + 1][1] - dirs[k][1] * dirs[k + 1][0]
                path.turn(radius[k + 1], math.copysign(math.pi / 2, cross))
        roads.append((node_ids[chain[0]], node_ids[chain[-1]], path))
    for a, path, tip in spurs:
        roads.append((node_ids[a], len(nodes), path))
        nodes.append(np.asarray(tip, float))
    count = np.zeros(len(nodes), int)
    for n0, n1, _ in roads:
        count[n0] += 1
        count[n1] += 1
    return OrganicNetwork(np.array(nodes, np.float64).reshape(-1, 2), roads, count == 1)


__all__ = ["SETBACK", "LaneSim", "OrganicNetwork", "Path", "crossing_connector", "multilane_conflict_matrix",
           "multilane_grid_graph", "offset_segment", "organic_network", "path_graph", "reverse_segment",
           "swept_rectangles"]
