"""Road traffic: a deterministic traffic simulation on a road graph (:mod:`.lanes`),
and the scene's vehicle record (pure NumPy).

Conventions as in :mod:`.model`: world x east, y north, z up, metres, seconds;
headings are radians counter-clockwise from +x (east).

**Simulation** (:class:`TrafficSim`).  Each vehicle follows a route of lanes and
connectors, choosing its next connector at random (from its own seeded stream) when
the route runs short.  Speeds follow the Intelligent Driver Model towards the
vehicle's desired speed, with the nearest obstacle ahead along its own route as the
leader: the rear of another vehicle on the same lane (or on the lane after a granted
box), or the stop line of a box it does not hold.  A box admits movements (incoming
direction -> outgoing direction) whose swept areas do not intersect
(:func:`.lanes.conflict_matrix`, for the largest vehicle plus :data:`CLEARANCE`): a vehicle
is granted it when no holder's movement conflicts with its own (vehicles on the same
connector may follow each other), the lane beyond has room for it behind everyone
ahead on that connector, and no vehicle that has waited longer than
:data:`PATIENCE` for a conflicting movement (and could go) would be passed; it holds
the box until its rear has left it.  A step never moves a front closer than
:data:`MIN_GAP_HARD` to the obstacle ahead (the obstacle only moves forward), so
vehicles on one path cannot overlap, and vehicles on different paths through a box
never share its swept area.

The state is stepped on the fixed grid ``t_k = k * dt`` from t = 0 and kept; asking
for a later time steps further.  The simulation is causal (step k depends only on
steps < k), so the pose at time t is the same whatever was asked before: a pure
function of (scene, t).  Poses between steps interpolate the arc length along the
route linearly; position and heading are exact functions of arc length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .lanes import Piece, RoadGraph, conflict_matrix

#: IDM parameters: max acceleration, comfortable deceleration (m/s^2), jam gap (m),
#: time headway (s), acceleration exponent
IDM_A, IDM_B, IDM_S0, IDM_T, IDM_DELTA = 1.5, 2.0, 2.0, 1.2, 4.0
#: hard floor of the bumper-to-obstacle gap a step may leave (m)
MIN_GAP_HARD = 0.5
#: strongest braking the model applies (m/s^2); the gap clamp backs it up
MAX_BRAKE = 8.0
#: margin added around every vehicle when deciding which movements of a crossing conflict (m)
CLEARANCE = 0.3
#: a vehicle waiting longer than this (s) at a crossing is not passed by conflicting ones
PATIENCE = 4.0
#: spacing of the vehicles' route keys in the flat segment table (longer than any route, m)
ROUTE_SPAN = 1e7


# --------------------------------------------------------------------------- simulation


class _Route:
    """One vehicle's route: pieces, their start offsets along the vehicle's path, and
    their occupancy keys (lane id >= 0, or -1 - node for a connector)."""

    def __init__(self, piece: Piece):
        self.pieces: list[Piece] = [piece]
        self.offsets: list[float] = [0.0]
        self.keys: list[int] = [piece.lane]
        self.lane = piece.lane  # id of the last lane appended
        self.end = piece.length


class TrafficSim:
    """Vehicles driving on a :class:`RoadGraph` (see the module doc).

    graph   : the road graph
    lane    : (V,) int, each vehicle's lane at t = 0
    s0      : (V,) float, arc length of each vehicle's centre along that lane at t = 0, m
    length  : (V,) float, vehicle lengths, m (bumper to bumper)
    speed   : (V,) float, desired speeds, m/s (also the speed at t = 0)
    seed    : int, seeds each vehicle's stream of turn choices
    dt      : simulation step, s

    Initial vehicles must lie wholly on their lanes without overlapping.
    """

    def __init__(self, graph: RoadGraph, lane, s0, length, speed, seed: int, dt: float = 0.1, width=None):
        self.graph, self.dt = graph, float(dt)
        self.length = [float(x) for x in length]
        w_max = max(width) if width is not None and len(width) else 2.7
        self._conflict = conflict_matrix(graph.road_width, max(self.length, default=5.0) + 2 * CLEARANCE,
                                         w_max + 2 * CLEARANCE)
        self.v0 = [float(x) for x in speed]
        V = len(self.length)
        self._rngs = [np.random.default_rng(q) for q in np.random.SeedSequence(seed).spawn(V)]
        self.routes = [_Route(graph.lanes[int(k)]) for k in lane]
        self._s = [float(x) for x in s0]
        self._v = list(self.v0)
        self._kf = [0] * V  # route piece of each front / rear
        self._kr = [0] * V
        self._held = [-1] * V        # node held by each vehicle
        self._held_end = [0.0] * V   # path offset where that box ends
        self._box = [[] for _ in graph.node_centre]  # per node: [vehicle, connector id, movement] holders
        self._request: dict[int, tuple] = {}  # vehicle -> (node, movement, first step denied, ready)
        self._hist = np.empty((256, V))  # arc length at t_k (row k), rows < self._steps filled
        self._hist[0] = self._s
        self._steps = 1
        self._table = None  # segment table of the routes (see _segments), rebuilt as they grow

    # -- routes
    def _extend(self, i: int, upto: float) -> None:
        r, g = self.routes[i], self.graph
        while r.end < upto:
            exits = g.exits.get(r.lane, [])
            if not exits:  # cannot happen on a grid (every lane end has a U-turn at least)
                return
            j = exits[int(self._rngs[i].integers(len(exits)))] if len(exits) > 1 else exits[0]
            conn = g.connectors[(r.lane, j)]
            for piece, key in ((conn, -1 - conn.cid), (g.lanes[j], j)):
                r.offsets.append(r.end)
                r.pieces.append(piece)
                r.keys.append(key)
                r.end += piece.length
            r.lane = j

    # -- stepping
    def _step(self) -> None:
        dt, L, v0 = self.dt, self.length, self.v0
        s, v = self._s, self._v
        V = len(s)
        sqrt_ab2 = 2.0 * math.sqrt(IDM_A * IDM_B)
        look = [60.0 if x * x < 60.0 * IDM_B else x * x / (2 * IDM_B) + 30.0 for x in v]  # max(60, brake + 30)
        occ: dict[int, list[tuple[float, int]]] = {}  # piece key -> (rear on piece, vehicle)
        for i in range(V):
            r = self.routes[i]
            front, rear = s[i] + L[i] / 2, s[i] - L[i] / 2
            if r.end < front + look[i] + 20.0:
                self._extend(i, front + look[i] + 60.0)
            offs, n = r.offsets, len(r.offsets)
            kf, kr = self._kf[i], self._kr[i]
            while kf + 1 < n and offs[kf + 1] <= front:
                kf += 1
            while kr + 1 < n and offs[kr + 1] <= rear:
                kr += 1
            self._kf[i], self._kr[i] = kf, kr
            for k in range(kr, kf + 1):
                occ.setdefault(r.keys[k], []).append((rear - offs[k], i))
        new_s, new_v = list(s), list(v)
        inf, held, kfs, krs, get = math.inf, self._held, self._kf, self._kr, occ.get
        for i in range(V):
            r = self.routes[i]
            offs, keys, pieces = r.offsets, r.keys, r.pieces
            n_pieces = len(pieces)
            si, vi = s[i], v[i]
            front = si + L[i] / 2
            gap, v_lead = inf, 0.0
            k, horizon = kfs[i], front + look[i]
            while k < n_pieces and offs[k] < horizon:
                for rear_local, j in get(keys[k], ()):
                    if j != i:
                        d = offs[k] + rear_local - front
                        if -1e-6 <= d < gap:
                            gap, v_lead = d, v[j]
                if gap < inf:
                    break
                if keys[k] >= 0 and k + 1 < n_pieces:  # a box ahead
                    node = pieces[k].node
                    if held[i] != node and not self._try_enter(i, node, offs[k + 1] - front, r, k, occ):
                        gap, v_lead = offs[k + 1] - front, 0.0
                        break
                k += 1
            acc = 1.0 - (vi / v0[i]) ** IDM_DELTA
            if gap < inf:
                s_star = vi * IDM_T + vi * (vi - v_lead) / sqrt_ab2
                s_star = IDM_S0 + (s_star if s_star > 0.0 else 0.0)
                acc -= (s_star / (gap if gap > 1e-3 else 1e-3)) ** 2
            acc *= IDM_A
            # turns ahead: slow down (at IDM_B) to each turn's speed limit by its start
            v_allow = inf
            for k in range(krs[i], min(kfs[i] + 4, n_pieces)):
                p = pieces[k]
                if p.vmax < inf and offs[k] + p.length > si:
                    ahead = offs[k] - si
                    va = math.sqrt(p.vmax * p.vmax + 2.0 * IDM_B * (ahead if ahead > 0.0 else 0.0))
                    if va < v_allow:
                        v_allow = va
            if vi + acc * dt > v_allow:
                acc = min(acc, (v_allow - vi) / dt)
            if acc < -MAX_BRAKE:
                acc = -MAX_BRAKE
            vn = vi + acc * dt
            if vn < 0.0:
                vn = 0.0
            ds = 0.5 * (vi + vn) * dt
            if gap < inf:
                limit = gap - MIN_GAP_HARD
                if limit < 0.0:
                    limit = 0.0
                if ds > limit:
                    ds = limit
                    vn = min(vn, 2.0 * ds / dt)
            new_s[i] = si + ds
            new_v[i] = vn
        self._s, self._v = new_s, new_v
        for i in range(V):  # release boxes the rear has left
            if self._held[i] >= 0 and new_s[i] - L[i] / 2 >= self._held_end[i]:
                box = self._box[self._held[i]]
                box[:] = [h for h in box if h[0] != i]
                self._held[i] = -1
        if self._steps == len(self._hist):
            self._hist = np.concatenate([self._hist, np.empty_like(self._hist)])
        self._hist[self._steps] = new_s
        self._steps += 1

    def _try_enter(self, i, node, stop, r: _Route, k, occ) -> bool:
        """Grant box ``node`` to vehicle ``i`` (``stop`` metres before it) if possible:
        its movement must not conflict with any holder's (the same connector may be
        shared: followers on one path keep their IDM gap), the exit lane must have
        room for it behind everyone ahead on that path, and no vehicle that has waited
        longer than PATIENCE seconds at this box for a conflicting movement (and could
        go) may be passed."""
        if self._held[i] >= 0 or k + 2 >= len(r.pieces):
            return False
        v = self._v[i]
        if stop > v * v / (2 * IDM_B) + v * IDM_T + IDM_S0 + 3.0:  # not near yet
            return False
        conn, C = r.pieces[k + 1], self._conflict
        box = self._box[node]
        now = self._steps
        req = self._request.get(i)
        since = req[2] if req is not None and req[0] == node else now
        same = [h[0] for h in box if h[1] == conn.cid and h[0] != i]
        need = self.length[i] + IDM_S0 + sum(self.length[j] + IDM_S0 for j in same)
        ready = all(j == i or j in same or rear_local >= need for rear_local, j in occ.get(r.keys[k + 2], ()))
        free = ready and not any(h[0] != i and h[1] != conn.cid and C[h[2], conn.move] for h in box)
        if free:
            patience = PATIENCE / self.dt
            for w, (n_w, m_w, since_w, ready_w) in self._request.items():
                if (w != i and n_w == node and ready_w and since_w < since and now - since_w >= patience
                        and C[m_w, conn.move]):
                    free = False
                    break
        if not free:
            self._request[i] = (node, conn.move, since, ready)
            return False
        self._request.pop(i, None)
        box.append((i, conn.cid, conn.move))
        self._held[i] = node
        self._held_end[i] = r.offsets[k + 2]
        return True

    def arc_length(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(s (F, V) arc length of each centre along its route, m; speed (F, V), m/s)
        at ``times`` (F,) seconds (negative times clamp to 0)."""
        t = np.maximum(np.asarray(times, np.float64), 0.0)
        kmax = int(np.floor(t.max() / self.dt)) + 1 if len(t) else 0
        while self._steps <= kmax:
            self._step()
        hist = self._hist
        k = np.minimum(np.floor(t / self.dt).astype(np.int64), kmax - 1) if kmax > 0 else np.zeros(len(t), int)
        frac = (t - k * self.dt) / self.dt
        s0, s1 = hist[k], hist[k + 1]
        return s0 + frac[:, None] * (s1 - s0), (s1 - s0) / self.dt

    def _segments(self) -> dict[str, np.ndarray]:
        """Every route's segments as flat arrays (S,), ordered by vehicle then path
        offset; ``key`` = vehicle * ROUTE_SPAN + start offset is sorted."""
        n = sum(len(r.pieces) for r in self.routes)
        if self._table is not None and self._table["n_pieces"] == n:
            return self._table
        rows = []
        for i, r in enumerate(self.routes):
            for off, piece in zip(r.offsets, r.pieces):
                o = off
                for sg in piece.segments:
                    rows.append((i, o, sg.kind == "arc", *sg.start, *sg.direction, *sg.centre, sg.radius,
                                 sg.angle0, sg.turn))
                    o += sg.length
        a = np.array(rows, np.float64)
        vid = a[:, 0].astype(np.int64)
        self._table = {"n_pieces": n, "key": vid * ROUTE_SPAN + a[:, 1], "start_off": a[:, 1],
                       "arc": a[:, 2] > 0, "start": a[:, 3:5], "dir": a[:, 5:7], "centre": a[:, 7:9],
                       "radius": a[:, 9], "angle0": a[:, 10], "turn": a[:, 11],
                       "first": np.searchsorted(vid, np.arange(len(self.routes)))}
        return self._table

    def poses(self, times: np.ndarray):
        """Centre poses at ``times`` (F,): (xy (F, V, 2) m, heading (F, V) rad,
        speed (F, V) m/s, yaw rate (F, V) rad/s)."""
        s, speed = self.arc_length(times)
        tb = self._segments()
        V = s.shape[1]
        q = np.arange(V) * ROUTE_SPAN + s  # (F, V)
        seg = np.searchsorted(tb["key"], q, side="right") - 1
        seg = np.maximum(seg, tb["first"][None, :])  # s < 0 cannot occur; guard anyway
        u = s - tb["start_off"][seg]
        arc = tb["arc"][seg]
        # lines
        d = tb["dir"][seg]
        xy = tb["start"][seg] + u[..., None] * d
        hd = np.arctan2(d[..., 1], d[..., 0])
        curv = np.zeros_like(u)
        if arc.any():
            r, turn = tb["radius"][seg][arc], tb["turn"][seg][arc]
            ang = tb["angle0"][seg][arc] + turn * u[arc] / r
            xy[arc] = tb["centre"][seg][arc] + r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
            hd[arc] = ang + turn * np.pi / 2
            curv[arc] = turn / r
        return xy, hd, speed, curv * speed


# --------------------------------------------------------------------------- scene record


@dataclass(eq=False)
class Traffic:
    """Every vehicle of a scene (parked and in-lane), and the simulation that drives
    the moving ones.  V vehicles, M of them moving.

    part_index   : (V,) int64 index of each vehicle's part in ``Scene.parts``
    instance_id  : (V,) uint16, class_id (V,) uint8 (the part's ids)
    kind         : (V,) uint8 index into :data:`swarmgen.config.traffic.VEHICLE_KINDS`
    size         : (V, 3) float64 length, width, height of the oriented box, metres
    centre_local : (V, 3) float64 box centre in the vehicle frame (x forward, z up from
                   the reference point), metres
    origin       : (V, 4) float64 reference pose at t = 0 (x, y, z metres, heading rad):
                   the pose the part's vertices were placed at
    moving       : (V,) bool, driven by ``sim`` (vehicle ``sim_index[v]`` there)
    sim          : :class:`TrafficSim` or None when nothing moves
    ground       : the scene's height field (``scene.terrain.Terrain``, anything with
                   ``height(xy (..., 2)) -> (...)`` metres) or None on a flat map.  On
                   terrain a moving vehicle keeps its height above the ground at its
                   reference point: z(t) = origin z + h(xy(t)) - h(origin xy); its frame
                   stays level (no pitch or roll on slopes; the ends of a vehicle of
                   length L sit about slope * L / 2 above or below the road there)
    """

    part_index: np.ndarray
    instance_id: np.ndarray
    class_id: np.ndarray
    kind: np.ndarray
    size: np.ndarray
    centre_local: np.ndarray
    origin: np.ndarray
    moving: np.ndarray
    sim_index: np.ndarray
    sim: TrafficSim | None = None
    ground: object = None

    def _lift(self, xy: np.ndarray) -> np.ndarray:
        """(F, V) height change h(xy) - h(origin xy) of the reference points ``xy``
        (F, V, 2) (zeros on a flat map)."""
        if self.ground is None:
            return np.zeros(xy.shape[:-1])
        return self.ground.height(xy) - self.ground.height(self.origin[:, :2])[None]

    @property
    def moving_parts(self) -> np.ndarray:
        """(M,) part indices of the moving vehicles (the order of :meth:`deltas`)."""
        return self.part_index[self.moving]

    def reference(self, times) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Reference poses at ``times`` (F,) s: (xy (F, V, 2) m, heading (F, V) rad,
        speed (F, V) m/s, yaw rate (F, V) rad/s); parked vehicles keep their origin."""
        t = np.atleast_1d(np.asarray(times, np.float64))
        F, V = len(t), len(self.part_index)
        xy = np.broadcast_to(self.origin[:, :2], (F, V, 2)).copy()
        hd = np.broadcast_to(self.origin[:, 3], (F, V)).copy()
        speed, yaw = np.zeros((F, V)), np.zeros((F, V))
        if self.sim is not None and self.moving.any():
            m = self.moving
            s_xy, s_hd, s_v, s_yaw = self.sim.poses(t)
            idx = self.sim_index[m]
            xy[:, m], hd[:, m], speed[:, m], yaw[:, m] = s_xy[:, idx], s_hd[:, idx], s_v[:, idx], s_yaw[:, idx]
        return xy, hd, speed, yaw

    def states(self, times) -> dict[str, np.ndarray]:
        """The vehicle table at ``times`` (F,) seconds, world frame:

        position (F, V, 3) float64 box centre, m; heading (F, V) float64 yaw of the
        length axis, rad counter-clockwise from +x, in [-pi, pi); velocity (F, V, 3) float64 of the
        box centre, m/s."""
        xy, hd, speed, yaw = self.reference(times)
        c, s = np.cos(hd), np.sin(hd)
        cx, cy = self.centre_local[:, 0], self.centre_local[:, 1]
        off = np.stack([c * cx - s * cy, s * cx + c * cy], axis=-1)  # (F, V, 2)
        F, V = hd.shape
        position = np.empty((F, V, 3))
        position[..., :2] = xy + off
        position[..., 2] = self.origin[:, 2] + self.centre_local[:, 2]
        if self.ground is not None:
            position[..., 2] += self._lift(xy)
        velocity = np.zeros((F, V, 3))
        velocity[..., 0] = speed * c - yaw * off[..., 1]
        velocity[..., 1] = speed * s + yaw * off[..., 0]
        heading = (hd + np.pi) % (2 * np.pi) - np.pi  # in [-pi, pi)
        return {"position": position, "heading": heading, "velocity": velocity}

    def deltas(self, times) -> np.ndarray:
        """(F, M, 4, 4) rigid motions ``world_from_part(t) @ inv(world_from_part(0))`` of
        the moving vehicles (order of :attr:`moving_parts`) at ``times`` (F,) s."""
        t = np.atleast_1d(np.asarray(times, np.float64))
        m = self.moving
        out = np.zeros((len(t), int(m.sum()), 4, 4))
        if not m.any():
            return out
        xy, hd, _, _ = self.reference(t)
        xy, dh = xy[:, m], hd[:, m] - self.origin[m, 3]
        c, s = np.cos(dh), np.sin(dh)
        x0, y0 = self.origin[m, 0], self.origin[m, 1]
        out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
        out[..., 2, 2] = out[..., 3, 3] = 1.0
        out[..., 0, 3] = xy[..., 0] - (c * x0 - s * y0)
        out[..., 1, 3] = xy[..., 1] - (s * x0 + c * y0)
        if self.ground is not None:
            out[..., 2, 3] = self.ground.height(xy) - self.ground.height(self.origin[m, :2])[None]
        return out
