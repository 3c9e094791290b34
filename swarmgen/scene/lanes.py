"""Lanes and connectors: the road graph vehicles drive (pure NumPy), and which
movements through a crossing conflict.

Conventions as in :mod:`.model`: world x east, y north, z up, metres, seconds;
headings are radians counter-clockwise from +x (east).  A path is a chain of
:class:`Segment` (lines and arcs, exact poses at any arc length); a :class:`Piece` is
a lane or a connector; a :class:`RoadGraph` holds them with the nodes and exits that
:class:`.traffic.TrafficSim` drives.  :mod:`.roads` builds the multi-lane and curved
graphs on the same pieces.

**Road graph** (:func:`build_road_graph`).  The neighbourhood's road lines (full-width
east-west roads at ``ys``, full-height north-south roads at ``xs``, all ``road_width``
wide) become nodes and directed lanes.  Every crossing is a node whose *box* is the
``road_width`` x ``road_width`` square where the two roads overlap.  The stubs between
a road's last crossing and the map edge are not driven (a 9 m road is too narrow for a
truck to turn on at a dead end, and leaving the map would break continuity).  Between
consecutive crossings of a road run two lanes, one per direction, on the right-hand side: a lane of direction ``d`` is
offset by ``road_width / 4`` to the right of the centre line and spans from one box's
edge to the next.  Inside a box, *connectors* join an incoming lane to every outgoing
lane except its reverse: straight (a line), right turn (quarter circle of radius
``road_width / 4`` about the kerb corner), left turn (radius ``3 road_width / 4``
about the far corner).  Only where no other exit exists (a map with a single road
line) a lane ends in a U-turn (line, half circle of radius ``road_width / 4`` about
the box centre, line), which trucks overhang slightly.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

#: lateral acceleration allowed in turns (m/s^2): a turn of radius r is driven at
#: most at sqrt(A_LAT r) (2.6 m/s round a right-turn kerb, 4.5 m/s turning left)
A_LAT = 3.0


# --------------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class Segment:
    """A path primitive.  ``kind`` "line": from ``start`` along unit ``direction``;
    "arc": about ``centre`` with ``radius``, from angle ``angle0`` (radians), turning
    counter-clockwise if ``turn`` = +1, clockwise if -1.  ``length`` in metres."""

    kind: str
    length: float
    start: tuple[float, float] = (0.0, 0.0)
    direction: tuple[float, float] = (1.0, 0.0)
    centre: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0
    angle0: float = 0.0
    turn: int = 1


def line_segment(p, d, length) -> Segment:
    """A line from ``p`` (2,) along the unit vector ``d`` (2,), ``length`` metres."""
    return Segment("line", float(length), start=(float(p[0]), float(p[1])), direction=(float(d[0]), float(d[1])))


def arc_segment(centre, radius, start_point, turn, sweep) -> Segment:
    """An arc about ``centre`` (2,) of ``radius`` from ``start_point`` (2,) on the circle,
    counter-clockwise (``turn`` +1) or clockwise (-1) through ``sweep`` radians."""
    a0 = float(np.arctan2(start_point[1] - centre[1], start_point[0] - centre[0]))
    return Segment("arc", float(radius * sweep), centre=(float(centre[0]), float(centre[1])),
                   radius=float(radius), angle0=a0, turn=int(turn))


def segment_pose(seg: Segment, u: np.ndarray):
    """Pose at arc length ``u`` (N,) along ``seg``: (xy (N, 2), heading (N,), curvature (N,))."""
    u = np.asarray(u, np.float64)
    if seg.kind == "line":
        d = np.array(seg.direction)
        xy = np.array(seg.start) + u[:, None] * d
        return xy, np.full(len(u), np.arctan2(d[1], d[0])), np.zeros(len(u))
    a = seg.angle0 + seg.turn * u / seg.radius
    xy = np.array(seg.centre) + seg.radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    return xy, a + seg.turn * np.pi / 2, np.full(len(u), seg.turn / seg.radius)


@dataclass(frozen=True)
class Piece:
    """A lane or a connector: consecutive segments (tangent-continuous), total ``length``.

    lane : lane id for a lane piece, -1 for a connector
    node : for a lane the node at its end, for a connector the node whose box it crosses
    vmax : speed limit on the piece, m/s (sqrt(A_LAT r) on turns, inf elsewhere)
    cid  : connector id (unique in the graph), -1 for a lane
    move : a connector's movement, 4 * (incoming direction) + (outgoing direction), with
           directions numbered east 0, north 1, west 2, south 3; -1 for a lane
    """

    segments: tuple[Segment, ...]
    length: float
    lane: int = -1
    node: int = -1
    vmax: float = math.inf
    cid: int = -1
    move: int = -1

    def pose(self, u: np.ndarray):
        """(xy (N, 2), heading (N,), curvature (N,)) at arc lengths ``u`` (N,) in [0, length]."""
        u = np.asarray(u, np.float64)
        xy, hd, k = np.empty((len(u), 2)), np.empty(len(u)), np.empty(len(u))
        s0 = 0.0
        for i, seg in enumerate(self.segments):
            last = i == len(self.segments) - 1
            m = (u >= s0) & ((u < s0 + seg.length) | last)
            if m.any():
                xy[m], hd[m], k[m] = segment_pose(seg, np.clip(u[m] - s0, 0.0, seg.length))
            s0 += seg.length
        return xy, hd, k


@dataclass
class RoadGraph:
    """Nodes, right-hand lanes and connectors of a road grid (see the module doc).

    node_centre  : (n_nodes, 2) box centres, metres
    lanes        : lane pieces (one line segment each); ``lanes[i].node`` = node at its end
    lane_from    : (n_lanes,) node at each lane's start
    connectors   : (in lane, out lane) -> connector piece
    exits        : in lane -> out lanes reachable through its end node (sorted)
    """

    road_width: float
    node_centre: np.ndarray
    lanes: list[Piece]
    lane_from: np.ndarray
    connectors: dict[tuple[int, int], Piece] = field(default_factory=dict)
    exits: dict[int, list[int]] = field(default_factory=dict)

    def locate(self, x: float, y: float, heading: float, tol: float = 0.25):
        """(lane id, arc length) of the lane through (x, y) driving along ``heading``, or None."""
        d = np.array([np.cos(heading), np.sin(heading)])
        for i, lane in enumerate(self.lanes):
            seg = lane.segments[0]
            if np.dot(d, seg.direction) < 0.99:
                continue
            rel = np.array([x, y]) - np.array(seg.start)
            along = float(rel @ np.array(seg.direction))
            across = float(abs(rel[0] * seg.direction[1] - rel[1] * seg.direction[0]))
            if across < tol and 0.0 <= along <= seg.length:
                return i, along
        return None


def _dir_index(d) -> int:
    """0 east, 1 north, 2 west, 3 south for a unit axis vector."""
    return int(round(np.arctan2(d[1], d[0]) / (np.pi / 2))) % 4


def right_of(d: np.ndarray) -> np.ndarray:
    """(2,) the direction ``d`` (2,) turned a quarter clockwise (to its right)."""
    return np.array([d[1], -d[0]])


def box_connector(c: np.ndarray, h: float, o: float, d: np.ndarray, d2: np.ndarray, node: int) -> Piece:
    """Connector through the box at ``c`` (half size ``h``, lane offset ``o``) from
    direction ``d`` into direction ``d2`` (unit axis vectors)."""
    entry = c - h * d + o * right_of(d)
    cross = d[0] * d2[1] - d[1] * d2[0]
    if np.dot(d, d2) > 0.5:  # straight
        segs = (line_segment(entry, d, 2 * h),)
    elif cross < -0.5:  # right turn: clockwise about the kerb corner
        r = h - o
        segs = (arc_segment(entry + r * right_of(d), r, entry, -1, np.pi / 2),)
    elif cross > 0.5:  # left turn: counter-clockwise about the far corner
        r = h + o
        segs = (arc_segment(entry - r * right_of(d), r, entry, 1, np.pi / 2),)
    else:  # U-turn: in to the centre line, half circle to the left, out again
        mid = c + o * right_of(d)
        segs = (line_segment(entry, d, h), arc_segment(c, o, mid, 1, np.pi), line_segment(c - o * right_of(d), -d, h))
    radius = min([sg.radius for sg in segs if sg.kind == "arc"], default=math.inf)
    return Piece(segs, float(sum(sg.length for sg in segs)), node=node, vmax=math.sqrt(A_LAT * radius),
                 move=4 * _dir_index(d) + _dir_index(d2))


def build_road_graph(xs: np.ndarray, ys: np.ndarray, bounds: tuple[float, float, float, float],
                     road_width: float) -> RoadGraph:
    """The road graph of east-west roads at ``ys`` and north-south roads at ``xs`` (centre
    lines, metres) on the map ``bounds`` = (x_lo, y_lo, x_hi, y_hi)."""
    x_lo, y_lo, x_hi, y_hi = bounds
    h, o = road_width / 2, road_width / 4
    nodes: dict[tuple, int] = {}
    centres: list[tuple[float, float]] = []

    def node(key, xy):
        if key not in nodes:
            nodes[key] = len(centres)
            centres.append(xy)
        return nodes[key]

    lanes: list[Piece] = []
    lane_from: list[int] = []
    lane_dir: list[np.ndarray] = []
    roads = [(0, float(y), np.sort(xs), x_lo, x_hi) for y in ys] + [(1, float(x), np.sort(ys), y_lo, y_hi) for x in xs]
    for axis, c, cuts, _lo, _hi in roads:
        keys = []
        for i, a in enumerate(cuts):  # crossings are shared by the two roads
            ix = i if axis == 0 else int(np.flatnonzero(xs == c)[0])
            iy = int(np.flatnonzero(ys == c)[0]) if axis == 0 else i
            keys.append((("cross", ix, iy), float(a)))
        chain = sorted(keys, key=lambda kv: kv[1])
        ids = [node(k, (a, c) if axis == 0 else (c, a)) for k, a in chain]
        along = np.array([1.0, 0.0]) if axis == 0 else np.array([0.0, 1.0])
        for (_, a0), (_, a1), n0, n1 in zip(chain[:-1], chain[1:], ids[:-1], ids[1:]):
            length = a1 - a0 - 2 * h
            if length <= 0:
                continue
            for d, start_a, nf, nt in ((along, a0 + h, n0, n1), (-along, a1 - h, n1, n0)):
                base = np.array([start_a, c]) if axis == 0 else np.array([c, start_a])
                start = base + o * right_of(d)
                lanes.append(Piece((line_segment(start, d, length),), float(length), lane=len(lanes), node=nt))
                lane_from.append(nf)
                lane_dir.append(d)
    g = RoadGraph(road_width, np.array(centres, np.float64).reshape(-1, 2), lanes, np.array(lane_from, np.int64))
    out_of: dict[int, list[int]] = {}
    for j in range(len(lanes)):
        out_of.setdefault(int(lane_from[j]), []).append(j)
    for i, lane in enumerate(lanes):
        n = lane.node
        outs = out_of.get(n, [])
        forward = [j for j in outs if np.dot(lane_dir[j], lane_dir[i]) > -0.5]
        choice = forward or [j for j in outs if np.dot(lane_dir[j], lane_dir[i]) <= -0.5]
        g.exits[i] = sorted(choice)
        for j in choice:
            c = box_connector(g.node_centre[n], h, o, lane_dir[i], lane_dir[j], n)
            g.connectors[(i, j)] = dataclasses.replace(c, cid=len(g.connectors))
    return g


def conflict_matrix(road_width: float, length: float, width: float, step: float = 0.25) -> np.ndarray:
    """(16, 16) bool: movements (see :attr:`Piece.move`) of one crossing whose swept
    areas intersect, for vehicles up to ``length`` x ``width`` metres.

    A movement's swept area is the union of the vehicle's footprint at every centre
    position from the front touching the box (centre ``length / 2`` before the
    connector) to the rear leaving it (``length / 2`` after): the time it holds the
    box.  Footprints are sampled every ``step`` metres and compared by separating axes.
    """
    h, o = road_width / 2, road_width / 4
    axes = [np.array(a, float) for a in ((1, 0), (0, 1), (-1, 0), (0, -1))]
    boxes = {}
    for a in range(4):
        for b in range(4):
            conn = box_connector(np.zeros(2), h, o, axes[a], axes[b], -1)
            u = np.arange(-length / 2, conn.length + length / 2 + step, step)
            xy, hd, _ = conn.pose(np.clip(u, 0.0, conn.length))
            before, after = u < 0, u > conn.length
            xy[before] += u[before, None] * axes[a]
            xy[after] += (u[after] - conn.length)[:, None] * axes[b]
            c, s_ = np.cos(hd), np.sin(hd)
            ax, ay = np.stack([c, s_], -1) * length / 2, np.stack([-s_, c], -1) * width / 2
            boxes[4 * a + b] = np.stack([xy + ax + ay, xy + ax - ay, xy - ax - ay, xy - ax + ay], 1)
    C = np.zeros((16, 16), bool)
    for m1, A in boxes.items():
        for m2, B in boxes.items():
            if m2 >= m1:
                C[m1, m2] = C[m2, m1] = _any_overlap(A, B)
    return C


def _any_overlap(A: np.ndarray, B: np.ndarray) -> bool:
    """Whether any rectangle of A (n, 4, 2) intersects any of B (m, 4, 2) (corners in order)."""
    sep = np.zeros((len(A), len(B)), bool)
    for P, Q, flip in ((A, B, False), (B, A, True)):
        e = P[:, 1:3] - P[:, 0:2]  # (p, 2 edges, 2)
        n = np.stack([-e[..., 1], e[..., 0]], -1)  # (p, 2, 2) edge normals
        own = np.einsum("pck,pak->pac", P, n)  # (p, 2, 4)
        other = np.einsum("qck,pak->pqac", Q, n)  # (p, q, 2, 4)
        s_ = ((own.max(-1)[:, None] < other.min(-1)) | (other.max(-1) < own.min(-1)[:, None])).any(-1)
        sep |= s_.T if flip else s_
    return not sep.all()
