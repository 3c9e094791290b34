"""Vehicle boxes: 3-D boxes in the world, and per view their 2-D boxes, occlusion,
truncation and visibility (pure NumPy).

**3-D boxes** are the vehicle table's (``vehicles/position`` box centre, ``size``
length / width / height, ``heading`` yaw of the length axis): an oriented box whose
corners :func:`box_corners` gives; it contains the vehicle's mesh exactly (it is the
axis-aligned box of the vehicle's pieces in its own frame).

**Image coordinates** are those of ``K`` (docs/format.md): pixel (r, c) has its centre
at (u, v) = (c, r) and covers [c - 0.5, c + 0.5] x [r - 0.5, r + 0.5].  Every 2-D box
is (x0, y0, x1, y1) in these coordinates; a box tight around pixels has its edges on
the outer pixel edges (x0 = c_min - 0.5, x1 = c_max + 0.5), so its width is the number
of columns it spans.  (COCO's [x, y, w, h] with pixel corners at integers is
(x0 + 0.5, y0 + 0.5, x1 - x0, y1 - y0).)

Per view n and vehicle v (``N`` views of one frame, ``V`` vehicles):

- ``box2d`` (N, V, 4): tight around the vehicle's visible pixels (``instance`` equal to
  its instance id); NaN where it has none.
- ``box2d_projected`` (N, V, 4): bounds of the projection of its 3-D box, the part in
  front of the plane z = ``near`` (camera frame) — the box is clipped there, so the
  bounds stay finite; not clipped to the image; NaN where the box lies wholly behind.
- ``visible_pixels`` (N, V): number of visible pixels.
- ``silhouette_pixels`` (N, V): pixels of the image whose centre the vehicle's own
  mesh covers when nothing else is drawn (its unoccluded silhouette), beyond the
  plane z = ``near``, decided exactly at the pixel centres — the rule the rasterisers
  follow.  The vehicles of the neighbourhood are unions of closed convex pieces (body,
  cabin, wheels; cab, cargo box, ...): a centre is covered when its ray meets a piece,
  a slab test against the piece's facet planes (:func:`piece_silhouettes`).  A
  vehicle mesh that is not such a union uses an edge test on its triangles facing the
  camera, clipped at z = ``near`` (:func:`silhouettes`); both agree with a ray cast.
- ``visible_fraction`` (N, V) = visible / silhouette pixels (occlusion by other
  objects; 1 = unoccluded), 0 where the silhouette has no pixel in the image; capped
  at 1 (a pixel-centre tie on a silhouette edge may go the renderer's way).
- ``truncation`` (N, V) = fraction of the silhouette outside the image, counted on the
  pixel centres of the window of :data:`WINDOW` image sizes around the image
  (W x H each side); a silhouette reaching beyond that window counts only its part
  inside it.  1 where no part of the silhouette is in the image (also for a vehicle
  wholly behind the camera).

A drone sees a vehicle when ``visible_pixels > 0``; vehicles no drone sees keep their
rows (zeros, NaN boxes).
"""

from __future__ import annotations

import numpy as np

from .fine import closed_convex

#: the silhouette is counted on the pixel centres of the image grown by this many
#: image widths / heights on each side (for the truncation)
WINDOW = 1

# corner k of a box: bit 2 = +x (length), bit 1 = +y (width), bit 0 = +z (height)
_SIGNS = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], np.float64) * 2 - 1
# the 12 edges of a box as corner pairs (corners differing in one bit)
_EDGES = np.array([(a, a | b) for a in range(8) for b in (1, 2, 4) if not a & b])


def box_corners(position: np.ndarray, size: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """(..., 8, 3) float64 world corners of oriented boxes.

    position : (..., 3) box centre, metres; size : (..., 3) length, width, height, metres
    (broadcast against position); heading : (...) yaw of the length axis, rad
    counter-clockwise from +x.  Corner k has sign (+ if set) of bit 2 along the length,
    bit 1 along the width, bit 0 along the height.
    """
    position = np.asarray(position, np.float64)
    half = np.broadcast_to(np.asarray(size, np.float64), position.shape) / 2
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    local = _SIGNS * half[..., None, :]                                   # (..., 8, 3)
    x = c * local[..., 0] - s * local[..., 1]
    y = s * local[..., 0] + c * local[..., 1]
    return position[..., None, :] + np.stack([x, y, local[..., 2]], axis=-1)


def _to_camera(points: np.ndarray, world_from_camera: np.ndarray) -> np.ndarray:
    """(N, ..., 3) camera-frame points of world ``points`` (..., 3) for N poses."""
    T = np.asarray(world_from_camera, np.float64)
    R, C = T[:, :3, :3], T[:, :3, 3]
    flat = points.reshape(-1, 3)
    out = np.matmul(flat[None] - C[:, None], R)                          # rows: R^T (X - C)
    return out.reshape((len(T),) + points.shape)


def projected_bounds(corners: np.ndarray, world_from_camera: np.ndarray, K: np.ndarray,
                     near: float) -> np.ndarray:
    """(N, V, 4) float64 (x0, y0, x1, y1) bounds of the projected boxes, NaN where a
    box lies wholly behind z = ``near``.

    corners : (V, 8, 3) world (:func:`box_corners`); world_from_camera : (N, 4, 4);
    K : (3, 3).  The box is clipped at the plane z = near: the bounds are those of its
    corners in front and of the points where its edges cross the plane (the vertices
    of the clipped box, whose projection is the convex hull of theirs).
    """
    Xc = _to_camera(corners, world_from_camera)                           # (N, V, 8, 3)
    front = Xc[..., 2] > near
    out = np.full(Xc.shape[:2] + (4,), np.nan)
    whole = front.all(-1)  # most boxes: wholly in front, the corners bound the projection
    P = Xc[whole]
    u = (K[0, 0] * P[..., 0] + K[0, 1] * P[..., 1]) / P[..., 2] + K[0, 2]
    v = K[1, 1] * P[..., 1] / P[..., 2] + K[1, 2]
    out[whole] = np.stack([u.min(-1), v.min(-1), u.max(-1), v.max(-1)], -1)
    part = front.any(-1) & ~whole  # straddling the plane: add where the edges cross it
    if part.any():
        X = Xc[part]
        a, b = X[:, _EDGES[:, 0]], X[:, _EDGES[:, 1]]                     # (S, 12, 3)
        da, db = a[..., 2] - near, b[..., 2] - near
        cross = (da > 0) != (db > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(cross, da / (da - db), 0.0)
        P = np.concatenate([X, a + (b - a) * t[..., None]], axis=-2)      # (S, 20, 3)
        ok = np.concatenate([X[..., 2] > near, cross], axis=-1)
        z = np.where(ok, P[..., 2], 1.0)
        u = (K[0, 0] * P[..., 0] + K[0, 1] * P[..., 1]) / z + K[0, 2]
        v = K[1, 1] * P[..., 1] / z + K[1, 2]
        inf = np.inf
        out[part] = np.stack([np.where(ok, u, inf).min(-1), np.where(ok, v, inf).min(-1),
                              np.where(ok, u, -inf).max(-1), np.where(ok, v, -inf).max(-1)], axis=-1)
    return out


def visible_boxes(instance: np.ndarray, instance_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tight boxes and pixel counts of the vehicles' visible pixels.

    instance : (N, H, W) uint16; instance_ids : (V,) the vehicles' instance ids.
    Returns (box2d (N, V, 4) float64 (x0, y0, x1, y1) pixel edges, NaN where none;
    visible_pixels (N, V) int64).
    """
    N, H, W = instance.shape
    V = len(instance_ids)
    ids = np.asarray(instance_ids, np.int64)
    lut = np.full(max(int(instance.max(initial=0)), int(ids.max(initial=0))) + 1, -1, np.int32)
    lut[ids] = np.arange(V)
    vi = lut[instance].ravel()                                             # (N H W,)
    flat = np.flatnonzero(vi >= 0)
    key = (flat // (H * W)) * V + vi[flat]
    r, c = (flat // W) % H, flat % W
    count = np.bincount(key, minlength=N * V)
    box = np.full((N * V, 4), np.nan)
    if len(key):
        order = np.argsort(key, kind="stable")
        k, r, c = key[order], r[order], c[order]
        start = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        u = k[start]
        box[u, 0] = np.minimum.reduceat(c, start) - 0.5
        box[u, 1] = np.minimum.reduceat(r, start) - 0.5
        box[u, 2] = np.maximum.reduceat(c, start) + 0.5
        box[u, 3] = np.maximum.reduceat(r, start) + 0.5
    return box.reshape(N, V, 4), count.reshape(N, V)


class VehicleMeshes:
    """The vehicles' triangles of a scene, for silhouettes (built once per scene).

    triangles : (T, 3, 3) float64 world corners at t = 0 (as stored in the parts);
    vehicle   : (T,) int64 vehicle index (order of ``scene.traffic``) of each triangle.
    """

    def __init__(self, scene):
        tr = scene.traffic
        self.n_vehicles = 0 if tr is None else len(tr.part_index)
        self._traffic = tr
        if tr is None:
            self.triangles, self.vehicle = np.zeros((0, 3, 3)), np.zeros(0, np.int64)
            self.normals = np.zeros((0, 3))
            self.pieces = False
            return
        tris = [scene.parts[p].vertices[scene.parts[p].faces] for p in tr.part_index]
        self.triangles = np.concatenate(tris).astype(np.float64)
        self.vehicle = np.repeat(np.arange(len(tris)), [len(t) for t in tris])
        self.normals = _normals(self.triangles)
        self._pieces(tris)

    def _pieces(self, tris) -> None:
        """The vehicles' closed convex pieces (connected components of their
        triangles that bound their own convex hull), for :func:`piece_silhouettes`;
        ``pieces`` is False when some vehicle is not made of such pieces.

        piece_first, piece_count (V,): vehicle v's pieces; piece_vertices (Pc, Vmax, 3)
        world at t = 0 (padded with the first vertex); piece_normal (Pc, Pl, 3),
        piece_offset (Pc, Pl): facet planes n . X <= d (padded: 0, +1e30)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        verts, planes, first, count = [], [], [], []
        self.pieces = True
        for tri in tris:
            key = np.round(tri.reshape(-1, 3), 6)
            _, vid = np.unique(key, axis=0, return_inverse=True)
            vid = vid.ravel()
            T = len(tri)
            g = coo_matrix((np.ones(3 * T), (np.repeat(np.arange(T), 3), T + vid)), shape=(T + vid.max() + 1,) * 2)
            _, comp = connected_components(g, directed=False)
            comp = comp[:T]
            first.append(len(verts))
            comps = np.unique(comp)
            area = [np.linalg.norm(_normals(tri[comp == c]), axis=1).sum() for c in comps]
            for c in comps[np.argsort(area)[::-1]]:  # the largest piece first
                piece = tri[comp == c]
                hull = closed_convex(piece)
                if hull is None:
                    self.pieces = False
                    return
                verts.append(np.unique(np.round(piece.reshape(-1, 3), 9), axis=0))
                planes.append(hull)
            count.append(len(verts) - first[-1])
        Vm, Pm = max(len(v) for v in verts), max(len(p[0]) for p in planes)
        self.piece_first, self.piece_count = np.array(first), np.array(count)
        self.piece_vertices = np.stack([np.concatenate([v, np.repeat(v[:1], Vm - len(v), 0)]) for v in verts])
        self.piece_normal = np.zeros((len(planes), Pm, 3))
        self.piece_offset = np.full((len(planes), Pm), 1e30)
        for i, (n, d) in enumerate(planes):
            self.piece_normal[i, :len(n)], self.piece_offset[i, :len(n)] = n, d
        self.piece_planes = np.array([len(p[0]) for p in planes], np.int64)
        self.piece_vehicle = np.repeat(np.arange(len(count)), count)

    def motion(self, time: float) -> np.ndarray:
        """(V, 4, 4) rigid motion of every vehicle from t = 0 to ``time`` s (identity
        for parked vehicles): its triangles at ``time`` are ``motion[v]`` applied to
        :attr:`triangles`."""
        D = np.broadcast_to(np.eye(4), (self.n_vehicles, 4, 4)).copy()
        tr = self._traffic
        if tr is not None and tr.moving.any():
            D[tr.moving] = tr.deltas([time])[0]
        return D

    def at(self, time: float) -> np.ndarray:
        """(T, 3, 3) world triangles with the moving vehicles posed at ``time`` s."""
        D = self.motion(time)[self.vehicle]
        return _rigid(D[:, :3, :3], D[:, :3, 3], self.triangles)


def _normals(tri: np.ndarray) -> np.ndarray:
    """(T, 3) unnormalised normals (counter-clockwise winding) of triangles (T, 3, 3)."""
    a, b = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _rigid(R: np.ndarray, t: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(Q, K, 3) points ``R_q X_qk + t_q`` for rotations R (Q, 3, 3), offsets t (Q, 3)
    and points X (Q, K, 3) (component-wise: faster than einsum for small K)."""
    out = np.empty_like(X)
    for i in range(3):
        out[..., i] = (R[:, None, i, 0] * X[..., 0] + R[:, None, i, 1] * X[..., 1] + R[:, None, i, 2] * X[..., 2]
                       + t[:, None, i])
    return out


def silhouettes(triangles: np.ndarray, vehicle: np.ndarray, pairs_view: np.ndarray, pairs_vehicle: np.ndarray,
                world_from_camera: np.ndarray, K: np.ndarray, shape: tuple[int, int], near: float,
                window: int = WINDOW, motion: np.ndarray | None = None,
                normals: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Silhouette pixel counts of (view, vehicle) pairs.

    triangles : (T, 3, 3) world triangles of all vehicles; vehicle : (T,) their vehicle
    index; pairs_view, pairs_vehicle : (P,) the pairs to count; world_from_camera :
    (N, 4, 4); K : (3, 3); shape : (H, W) of the image; motion : (V, 4, 4) rigid
    motions applied to each vehicle's triangles first (None: none); normals : (T, 3)
    the triangles' (unnormalised) normals, computed when None.  Returns (inside
    (P,) pixels of the image covered, total (P,) pixel centres covered within the window).
    """
    H, W = shape
    P = len(pairs_view)
    inside, total = np.zeros(P, np.int64), np.zeros(P, np.int64)
    if P == 0 or len(triangles) == 0:
        return inside, total
    # the triangles of every pair (a vehicle's triangles are contiguous)
    order = np.argsort(vehicle, kind="stable")
    first = np.searchsorted(vehicle[order], np.arange(vehicle.max() + 1))
    cnt = np.bincount(vehicle, minlength=vehicle.max() + 1)
    pc = cnt[pairs_vehicle]
    pair = np.repeat(np.arange(P), pc)
    tidx = order[np.repeat(first[pairs_vehicle] - np.cumsum(pc) + pc, pc) + np.arange(pc.sum())]
    M = np.linalg.inv(np.asarray(world_from_camera, np.float64))[pairs_view]   # (P, 4, 4) camera_from_world
    if motion is not None:
        M = M @ motion[pairs_vehicle]
    # keep the triangles facing the camera (outward normal towards its centre), tested
    # in the triangles' own frame (the camera centre mapped there) before transforming
    centre = -np.einsum("pji,pj->pi", M[:, :3, :3], M[:, :3, 3])          # (P, 3) inv(M) applied to 0
    tri = triangles[tidx]
    nrm = _normals(triangles)[tidx] if normals is None else normals[tidx]
    d = centre[pair] - tri[:, 0]
    keep = nrm[:, 0] * d[:, 0] + nrm[:, 1] * d[:, 1] + nrm[:, 2] * d[:, 2] > 0
    pair = pair[keep]
    X = _rigid(M[pair, :3, :3], M[pair, :3, 3], tri[keep])                # (Q, 3, 3) camera frame
    X, pair = _clip_near(X, pair, near)
    if len(X) == 0:
        return inside, total
    u = (K[0, 0] * X[..., 0] + K[0, 1] * X[..., 1]) / X[..., 2] + K[0, 2]  # (Q, 3)
    v = K[1, 1] * X[..., 1] / X[..., 2] + K[1, 2]
    lo_c, hi_c, lo_r, hi_r = -window * W, (window + 1) * W - 1, -window * H, (window + 1) * H - 1
    c0 = np.clip(np.ceil(u.min(1)), lo_c, hi_c + 1).astype(np.int64)
    c1 = np.clip(np.floor(u.max(1)), lo_c - 1, hi_c).astype(np.int64)
    r0 = np.clip(np.ceil(v.min(1)), lo_r, hi_r + 1).astype(np.int64)
    r1 = np.clip(np.floor(v.max(1)), lo_r - 1, hi_r).astype(np.int64)
    area2 = (u[:, 1] - u[:, 0]) * (v[:, 2] - v[:, 0]) - (u[:, 2] - u[:, 0]) * (v[:, 1] - v[:, 0])
    nc, nr = np.maximum(c1 - c0 + 1, 0), np.maximum(r1 - r0 + 1, 0)
    ok = (nc > 0) & (nr > 0) & (np.abs(area2) > 1e-12)
    u, v, c0, r0, nc, nr, area2, pair = u[ok], v[ok], c0[ok], r0[ok], nc[ok], nr[ok], area2[ok], pair[ok]
    # every pixel centre in every triangle's box, tested against the triangle's edges
    n = nc * nr
    tri = np.repeat(np.arange(len(n)), n)
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    cc = c0[tri] + k % nc[tri]
    rr = r0[tri] + k // nc[tri]
    sign = np.sign(area2)[tri]
    hit = np.ones(len(tri), bool)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        ua, va, ub, vb = u[tri, a], v[tri, a], u[tri, b], v[tri, b]
        e = (ub - ua) * (rr - va) - (vb - va) * (cc - ua)
        hit &= e * sign >= 0
    return _union_counts(P, pair, c0, r0, nc, nr, pair[tri[hit]], rr[hit], cc[hit], H, W)


class _Canvas:
    """One boolean canvas per pair spanning its items' pixel boxes (items: triangles
    or pieces, boxes (c0, r0, nc, nr)): marks covered pixel centres once however many
    items cover them, and counts them per pair."""

    def __init__(self, P, item_pair, c0, r0, nc, nr):
        big, small = np.iinfo(np.int64).max, np.iinfo(np.int64).min
        pc0, pr0 = np.full(P, big), np.full(P, big)
        pc1, pr1 = np.full(P, small), np.full(P, small)
        np.minimum.at(pc0, item_pair, c0)
        np.minimum.at(pr0, item_pair, r0)
        np.maximum.at(pc1, item_pair, c0 + nc - 1)
        np.maximum.at(pr1, item_pair, r0 + nr - 1)
        has = pc1 >= pc0
        self.pw = np.where(has, pc1 - pc0 + 1, 0)
        self.size = np.where(has, self.pw * (pr1 - pr0 + 1), 0)
        self.offset = np.cumsum(self.size) - self.size
        self.pc0, self.pr0, self.P = pc0, pr0, P
        self.cells = np.zeros(int(self.size.sum()), bool)

    def index(self, pair, rr, cc) -> np.ndarray:
        return self.offset[pair] + (rr - self.pr0[pair]) * self.pw[pair] + (cc - self.pc0[pair])

    def counts(self, H, W) -> tuple[np.ndarray, np.ndarray]:
        """(inside (P,) marked pixels in the H x W image, total (P,) marked)."""
        cells = np.flatnonzero(self.cells)
        p = np.searchsorted(self.offset, cells, side="right") - 1  # the last canvas starting at or before
        local = cells - self.offset[p]
        rr, cc = self.pr0[p] + local // self.pw[p], self.pc0[p] + local % self.pw[p]
        total = np.bincount(p, minlength=self.P)
        inside = np.bincount(p, weights=((rr >= 0) & (rr < H) & (cc >= 0) & (cc < W)),
                             minlength=self.P).astype(np.int64)
        return inside, total


def _union_counts(P, item_pair, c0, r0, nc, nr, hit_pair, rr, cc, H, W):
    """(inside (P,), total (P,)) distinct pixel centres hit per pair (hits: pair, row,
    col) of items with pixel boxes (c0, r0, nc, nr)."""
    canvas = _Canvas(P, item_pair, c0, r0, nc, nr)
    canvas.cells[canvas.index(hit_pair, rr, cc)] = True
    return canvas.counts(H, W)


def piece_silhouettes(meshes: "VehicleMeshes", pairs_view: np.ndarray, pairs_vehicle: np.ndarray,
                      world_from_camera: np.ndarray, K: np.ndarray, shape: tuple[int, int], near: float,
                      window: int = WINDOW, motion: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`silhouettes` from the vehicles' closed convex pieces (``meshes.pieces``):
    a pixel centre is covered when its ray meets a piece beyond z = ``near``, decided
    per piece by the slab test against its facet planes (inclusive, as the
    triangles' edge test), among the centres of the piece's projected box."""
    H, W = shape
    P = len(pairs_view)
    inside, total = np.zeros(P, np.int64), np.zeros(P, np.int64)
    if P == 0:
        return inside, total
    pc = meshes.piece_count[pairs_vehicle]
    pair = np.repeat(np.arange(P), pc)
    piece = np.repeat(meshes.piece_first[pairs_vehicle] - np.cumsum(pc) + pc, pc) + np.arange(pc.sum())
    M = np.linalg.inv(np.asarray(world_from_camera, np.float64))[pairs_view]   # (P, 4, 4) camera_from_world
    if motion is not None:
        M = M @ motion[pairs_vehicle]
    R, t = M[pair, :3, :3], M[pair, :3, 3]                                  # (Q, 3, 3), (Q, 3)
    X = _rigid(R, t, meshes.piece_vertices[piece])                          # (Q, Vmax, 3) camera frame
    z = X[..., 2]
    front_all, front_any = z.min(1) > near, z.max(1) > near
    lo_c, hi_c, lo_r, hi_r = -window * W, (window + 1) * W - 1, -window * H, (window + 1) * H - 1
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (K[0, 0] * X[..., 0] + K[0, 1] * X[..., 1]) / z + K[0, 2]
        v = K[1, 1] * X[..., 1] / z + K[1, 2]
    # pixel boxes: of the projected vertices when wholly in front, else the whole window
    c0 = np.where(front_all, np.ceil(np.where(front_all[:, None], u, 0).min(1)), lo_c)
    c1 = np.where(front_all, np.floor(np.where(front_all[:, None], u, 0).max(1)), hi_c)
    r0 = np.where(front_all, np.ceil(np.where(front_all[:, None], v, 0).min(1)), lo_r)
    r1 = np.where(front_all, np.floor(np.where(front_all[:, None], v, 0).max(1)), hi_r)
    c0, c1 = np.clip(c0, lo_c, hi_c + 1).astype(np.int64), np.clip(c1, lo_c - 1, hi_c).astype(np.int64)
    r0, r1 = np.clip(r0, lo_r, hi_r + 1).astype(np.int64), np.clip(r1, lo_r - 1, hi_r).astype(np.int64)
    nc, nr = np.maximum(c1 - c0 + 1, 0), np.maximum(r1 - r0 + 1, 0)
    ok = front_any & (nc > 0) & (nr > 0)
    items = np.flatnonzero(ok)
    if len(items) == 0:
        return inside, total
    pair, piece, R, t = pair[items], piece[items], R[items], t[items]
    c0, r0, nc, nr = c0[items], r0[items], nc[items], nr[items]
    # facet planes in the camera frame: n_c . X <= d_c
    n_c = np.einsum("qij,qpj->qpi", R, meshes.piece_normal[piece])          # (Q, Pl, 3)
    d_c = meshes.piece_offset[piece] + np.einsum("qpi,qi->qp", n_c, t)      # (Q, Pl)
    canvas = _Canvas(P, pair, c0, r0, nc, nr)
    # the vehicles' pieces in rounds by their rank within the vehicle (largest first:
    # a body before the wheels under it), each round skipping centres already covered
    rank = piece - meshes.piece_first[meshes.piece_vehicle[piece]]
    for rk in range(int(rank.max()) + 1):
        grp = np.flatnonzero(rank == rk)
        if not grp.size:  # no piece of this rank in view (e.g. only bodies, no wheels, project here)
            continue
        pl = int(meshes.piece_planes[piece[grp]].max())
        n = nc[grp] * nr[grp]
        it = np.repeat(grp, n)
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        cc = c0[it] + k % nc[it]
        rr = r0[it] + k // nc[it]
        idx = canvas.index(pair[it], rr, cc)
        todo = np.flatnonzero(~canvas.cells[idx])  # centres no piece covered yet
        it, cc, rr, idx = it[todo], cc[todo], rr[todo], idx[todo]
        ry = (rr - K[1, 2]) / K[1, 1]
        rx = (cc - K[0, 2] - K[0, 1] * ry) / K[0, 0]
        nn = n_c[it, :pl]                                                    # (m, pl, 3)
        a = nn[..., 0] * rx[:, None] + nn[..., 1] * ry[:, None] + nn[..., 2]  # n . ray (ray z = 1)
        b = d_c[it, :pl]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = b / a
        t_lo = np.maximum(np.where(a < 0, ratio, -np.inf).max(1), near)
        t_hi = np.where(a > 0, ratio, np.inf).min(1)
        hit = (t_lo <= t_hi) & np.all((a != 0) | (b >= 0), axis=1)
        canvas.cells[idx[hit]] = True
    return canvas.counts(H, W)


def _clip_near(X: np.ndarray, pair: np.ndarray, near: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangles (Q, 3, 3) camera frame clipped to z > near: those wholly in front
    kept, wholly behind dropped, the others cut into one or two triangles."""
    front = X[..., 2] > near
    k = front.sum(1)
    keep = k == 3
    out, owner = [X[keep]], [pair[keep]]
    for want, odd_is_front in ((1, True), (2, False)):
        sel = np.flatnonzero(k == want)
        if len(sel) == 0:
            continue
        odd = np.argmax(front[sel] == odd_is_front, axis=1)               # the vertex alone on its side
        roll = (odd[:, None] + np.arange(3)) % 3
        T = X[sel[:, None], roll]                                         # (S, 3, 3), odd vertex first
        A, B, Cv = T[:, 0], T[:, 1], T[:, 2]

        def cut(P, Q):  # the point of segment P-Q on the plane z = near
            t = (P[:, 2] - near) / (P[:, 2] - Q[:, 2])
            return P + (Q - P) * t[:, None]

        if odd_is_front:  # A in front: one triangle
            out.append(np.stack([A, cut(A, B), cut(A, Cv)], 1))
            owner.append(pair[sel])
        else:  # A behind: the quad B, C, C-A cut, B-A cut as two triangles
            ca, ba = cut(Cv, A), cut(B, A)
            out += [np.stack([B, Cv, ca], 1), np.stack([B, ca, ba], 1)]
            owner += [pair[sel], pair[sel]]
    return np.concatenate(out), np.concatenate(owner)


def vehicle_boxes(instance: np.ndarray, world_from_camera: np.ndarray, K: np.ndarray, vehicles: dict,
                  frame: int, meshes: VehicleMeshes, time: float, near: float,
                  window: int = WINDOW) -> dict[str, np.ndarray]:
    """The per-view box labels of one frame (see the module doc).

    instance : (N, H, W) uint16 rendered ids; world_from_camera : (N, 4, 4); K : (3, 3);
    vehicles : the shard's vehicle table (``store.shard.VEHICLE_SCHEMA``), ``frame`` its
    row; meshes : the scene's :class:`VehicleMeshes`; time : the frame's time, s (poses
    the moving vehicles); near : the camera's near plane, m.
    Returns box2d, box2d_projected (N, V, 4) float32; visible_pixels,
    silhouette_pixels (N, V) int32; visible_fraction, truncation (N, V) float32.
    """
    N, H, W = instance.shape
    corners = box_corners(vehicles["position"][frame], vehicles["size"], vehicles["heading"][frame])
    proj = projected_bounds(corners, world_from_camera, K, near)           # (N, V, 4)
    box, visible = visible_boxes(instance, vehicles["instance_id"])
    # only pairs whose projected box reaches the image can cover a pixel centre in it
    # (the others have no silhouette pixel in the image: truncation 1)
    lo, hi = np.array([-0.5, -0.5]), np.array([W - 0.5, H - 0.5])
    reach = np.isfinite(proj[..., 0]) & np.all(proj[..., 2:] >= lo, -1) & np.all(proj[..., :2] <= hi, -1)
    pv, pveh = np.nonzero(reach)
    if meshes.pieces:
        inside, total = piece_silhouettes(meshes, pv, pveh, world_from_camera, K, (H, W), near, window,
                                          meshes.motion(time))
    else:
        inside, total = silhouettes(meshes.triangles, meshes.vehicle, pv, pveh, world_from_camera, K, (H, W),
                                    near, window, meshes.motion(time), meshes.normals)
    sil = np.zeros(proj.shape[:2], np.int64)
    tot = np.zeros(proj.shape[:2], np.int64)
    sil[pv, pveh], tot[pv, pveh] = inside, total
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(sil > 0, np.minimum(visible / np.maximum(sil, 1), 1.0), 0.0)
        trunc = np.where(tot > 0, 1.0 - sil / np.maximum(tot, 1), 1.0)
    return {"box2d": box.astype(np.float32), "box2d_projected": proj.astype(np.float32),
            "visible_pixels": visible.astype(np.int32), "silhouette_pixels": sil.astype(np.int32),
            "visible_fraction": frac.astype(np.float32), "truncation": np.where(sil > 0, trunc, 1.0).astype(np.float32)}
