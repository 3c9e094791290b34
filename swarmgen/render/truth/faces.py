"""Which face of the scene each pixel hit, and its surface normal (pure NumPy).

The renderers report per pixel the part hit (``instance`` = part index + 1) and its
planar depth, not the triangle.  The triangle is recovered from the geometry: the
pixel's 3-D point ``X = T (d K^-1 [u, v, 1])`` (world, metres) lies on the plane of the
face that was rasterised there, so among the planes of its part the face hit is the
one ``X`` is nearest to (``|n . X - c|``, in metres).  A part's coplanar faces that
share a normal and a fine class form one plane group (they give the same normal
whichever of them was hit); the group's first face stands for it.

Rasterised depth puts ``X`` on the true plane up to float error (~1e-6 of the depth),
so the choice is exact except within that distance of an edge between two faces,
where either is the visible surface at the pixel's centre to within a rounding
error.  Where a part has coplanar faces with different fine classes (or a far-off
face whose plane happens to pass within ``tie`` of ``X``), the candidates within
``tie`` are told apart by which triangle contains ``X``.

Normals are the faces' geometric normals (from the winding: counter-clockwise seen
from outside), turned to face the camera (``n . (X - C) < 0``) so a two-sided
surface seen from behind still reports the side that was seen; camera frame, OpenCV
axes (x right, y down, z forward), unit length; the zero vector where nothing was hit.
"""

from __future__ import annotations

import numpy as np

from .visibility import camera_rays

TIE = 1e-3  # metres: plane distances closer than this are resolved by a containment test


class PlaneTable:
    """The plane groups of every part of a scene, concatenated (G groups in all).

    normal : (G, 3) float64 unit normals, world (posed at t = 0)
    offset : (G,) float64 plane offsets c (n . X = c), metres
    face   : (G,) int64 representative face of each group (index into its part's faces)
    start  : (n_parts + 1,) int64: part p's groups are ``start[p]:start[p + 1]``
    count  : (n_parts,) int64 number of groups of each part
    split  : (n_parts,) bool: the part has coplanar groups (faces of one plane with
             different ``Part.fine`` classes), resolved by containment
    group_of_face : per part, (T,) int64 group (within the part) of each face, -1 degenerate

    Ragged rather than padded, so one part with many faces (a terrain tile) costs its
    own rows only.
    """

    def __init__(self, scene):
        groups = [_plane_groups(p) for p in scene.parts]
        self.group_of_face = [g[3] for g in groups]
        self.split = np.array([g[4] for g in groups])
        self.count = np.array([len(g[0]) for g in groups], np.int64)
        self.start = np.concatenate([[0], np.cumsum(self.count)]).astype(np.int64)
        self.normal = np.concatenate([g[0] for g in groups])
        self.offset = np.concatenate([g[1] for g in groups])
        self.face = np.concatenate([g[2] for g in groups]).astype(np.int64)
        self._scene = scene
        moving = np.asarray(scene.moving_parts, np.int64)
        self._moving = moving
        # rows of the moving parts' groups, and which moving part each row belongs to
        self._rows = np.concatenate([np.arange(self.start[p], self.start[p + 1]) for p in moving]) \
            if len(moving) else np.zeros(0, np.int64)
        self._row_part = np.repeat(np.arange(len(moving)), self.count[moving]) if len(moving) else self._rows

    def at(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        """(normal (G, 3), offset (G,)) with the moving vehicles' planes posed at ``time`` s."""
        if len(self._moving) == 0:
            return self.normal, self.offset
        D = self._scene.traffic.deltas([time])[0]  # (M, 4, 4) world motion since t = 0
        normal, offset = self.normal.copy(), self.offset.copy()
        R, t = D[self._row_part, :3, :3], D[self._row_part, :3, 3]
        n = np.einsum("rij,rj->ri", R, self.normal[self._rows])
        normal[self._rows] = n
        offset[self._rows] = self.offset[self._rows] + np.einsum("ri,ri->r", n, t)
        return normal, offset


def _plane_groups(part):
    """Unique (normal, offset[, fine]) of a part's non-degenerate faces: (normals (G, 3),
    offsets (G,), a face of each (G,), the group of every face (T,), -1 degenerate, and
    whether two groups share a plane (coplanar faces of different fine classes))."""
    tri = part.vertices[part.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1)
    ok = length > 1e-12
    n = n / np.where(ok, length, 1.0)[:, None]
    c = np.einsum("ij,ij->i", n, tri[:, 0])
    key = np.c_[np.round(n, 6), np.round(c, 4)]
    fine = getattr(part, "fine", None)
    if fine is not None:
        key = np.c_[key, np.asarray(fine, np.float64)]
    faces = np.flatnonzero(ok)
    group = np.full(len(tri), -1, np.int64)
    if len(faces) == 0:  # a part of only degenerate faces: one dummy plane (never nearest)
        return np.zeros((1, 3)), np.full(1, np.inf), np.zeros(1, np.int64), group, False
    _, first, inverse = np.unique(key[faces], axis=0, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))  # groups in order of their first face
    group[faces] = rank[inverse.ravel()]
    first = faces[np.sort(first)]
    split = fine is not None and len(np.unique(key[first][:, :4], axis=0)) < len(first)
    return n[first], c[first], first, group, bool(split)


def hit_faces(scene, time: float, depth: np.ndarray, instance: np.ndarray, world_from_camera: np.ndarray,
              K: np.ndarray, planes: PlaneTable | None = None, tie: float = TIE):
    """The face hit by every pixel of N views of one frame, and its normal.

    scene : the Scene rendered; time : the frame's time, s (poses moving vehicles)
    depth : (N, H, W) float32 metres, 0 = nothing hit; instance : (N, H, W) uint16
    world_from_camera : (N, 4, 4) float64; K : (3, 3) float64
    planes : the scene's :class:`PlaneTable` (built here if None; cache it per scene)
    Returns (face (N, H, W) int64 index into the part's faces, -1 where nothing was
    hit; normal (N, H, W, 3) float32 unit normal of that face in each camera's frame
    (OpenCV axes), facing the camera, 0 where nothing was hit).
    """
    planes = PlaneTable(scene) if planes is None else planes
    normal_tab, offset_tab = planes.at(time)
    depth = np.asarray(depth)
    N, H, W = depth.shape
    T = np.asarray(world_from_camera, np.float64)
    face = np.full(N * H * W, -1, np.int64)
    normal = np.zeros((N * H * W, 3), np.float32)
    flat = np.flatnonzero((depth > 0).reshape(-1) & (np.asarray(instance).reshape(-1) > 0))
    if flat.size == 0:
        return face.reshape(N, H, W), normal.reshape(N, H, W, 3)
    rays = camera_rays(K, H, W)
    part = np.asarray(instance).reshape(-1)[flat].astype(np.int64) - 1
    view_start = np.searchsorted(flat, np.arange(N + 1) * (H * W))   # flat is sorted: views are runs
    best = np.zeros(len(flat), np.int64)
    # parts of one plane need no search; the pixels of the others get their world point
    multi = np.flatnonzero(planes.count[part] > 1)
    if multi.size:
        X = np.empty((multi.size, 3))
        m_start = np.searchsorted(multi, view_start)
        dflat = depth.reshape(-1)
        for k in range(N):
            seg = multi[m_start[k]:m_start[k + 1]]
            pix = flat[seg]
            Xc = rays[pix - k * H * W] * dflat[pix, None]
            X[m_start[k]:m_start[k + 1]] = Xc @ T[k, :3, :3].T + T[k, :3, 3]
        pm = part[multi]
        order = np.argsort(pm, kind="stable")
        ps = pm[order]
        Xs = X[order]                                                        # contiguous per part
        cut = np.flatnonzero(np.diff(ps)) + 1
        first = np.concatenate([[0], cut])
        last = np.concatenate([cut, [len(ps)]])
        bs = np.zeros(multi.size, np.int64)
        for a, e in zip(first, last):
            p = ps[a]
            g0, g1 = planes.start[p], planes.start[p + 1]
            dist = np.abs(Xs[a:e] @ normal_tab[g0:g1].T - offset_tab[g0:g1])  # (m, groups) metres
            b = np.argmin(dist, axis=1)
            if planes.split[p]:  # coplanar groups of different fine classes: which face holds X
                d0 = dist[np.arange(e - a), b]
                tied = np.flatnonzero((np.sort(dist, axis=1)[:, 1] - d0) < tie)
                if len(tied):
                    b[tied] = _containing(scene, time, planes, p, Xs[a:e][tied], dist[tied], tie)
            bs[a:e] = b
        best[multi[order]] = bs
    key = planes.start[part] + best                                          # row of the group hit
    face[flat] = np.take(planes.face, key)
    nw = np.take(normal_tab, key, axis=0)                                    # (P, 3) world
    pix = flat % (H * W)
    rx, ry = rays[:, 0], rays[:, 1]
    for k in range(N):  # to each camera's frame, turned towards the camera (ray = (rx, ry, 1))
        a, b = view_start[k], view_start[k + 1]
        nc = nw[a:b] @ T[k, :3, :3]                                          # R^T n
        q = pix[a:b]
        away = nc[:, 0] * rx[q] + nc[:, 1] * ry[q] + nc[:, 2] > 0
        nc[away] *= -1
        normal[flat[a:b]] = nc
    return face.reshape(N, H, W), normal.reshape(N, H, W, 3)


def _containing(scene, time, planes, p, X, dist, tie) -> np.ndarray:
    """For points of part ``p`` whose nearest plane groups tie, the group one of whose
    faces contains the point (the nearest group when none does)."""
    out = np.argmin(dist, axis=1)
    part = scene.parts[p]
    tri = scene.part_vertices(time)[p][part.faces]                   # (T, 3, 3)
    group = planes.group_of_face[p]                                  # (T,) group of each face
    for k in range(len(X)):
        cand = np.flatnonzero(dist[k] < dist[k].min() + tie)
        for g in cand[np.argsort(dist[k, cand])]:
            if any(_inside(tri[f], X[k]) for f in np.flatnonzero(group == g)):
                out[k] = g
                break
    return out


def _inside(t: np.ndarray, x: np.ndarray, eps: float = 1e-6) -> bool:
    """Is ``x`` (on the triangle's plane) inside triangle ``t`` (3, 3)?  Barycentric test."""
    e1, e2, w = t[1] - t[0], t[2] - t[0], x - t[0]
    d11, d12, d22 = e1 @ e1, e1 @ e2, e2 @ e2
    det = d11 * d22 - d12 * d12
    if det <= 0:
        return False
    b1 = (d22 * (w @ e1) - d12 * (w @ e2)) / det
    b2 = (d11 * (w @ e2) - d12 * (w @ e1)) / det
    return b1 >= -eps and b2 >= -eps and b1 + b2 <= 1 + eps


def surface_normals(scene, time: float, depth: np.ndarray, instance: np.ndarray,
                    world_from_camera: np.ndarray, K: np.ndarray, planes: PlaneTable | None = None) -> np.ndarray:
    """(N, H, W, 3) float32 unit normals in each camera's frame (OpenCV axes) of the
    faces hit (see the module doc), 0 where nothing was hit.  Arguments as :func:`hit_faces`."""
    return hit_faces(scene, time, depth, instance, world_from_camera, K, planes)[1]
