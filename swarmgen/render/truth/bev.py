"""Bird's-eye-view (BEV) semantic map from the scene geometry (pure NumPy).

A BEV map is a world-aligned grid of square cells of side ``cell`` metres: cell
(i, j) of a map with corner ``origin`` = (x0, y0) has its centre at world
``(x0 + (j + 0.5) cell, y0 + (i + 0.5) cell)`` — row i runs north, column j east
(``imshow(m, origin="lower")`` shows north up).  Every map's corner is a multiple of
``cell``, so all maps sample one global lattice of cell centres.

What a cell holds is the **topmost surface at its centre**: the first face hit by a
ray straight down through the centre (like an orthophoto: a tree crown hides the road
under it), faces of every orientation counted, at the scene's state at the frame's
time (moving vehicles posed by the traffic simulation), not seen through the drones'
images.  Channels: ``fine`` (uint8, :data:`swarmgen.config.scene.FINE_CLASSES`; 0 =
none, nothing below), ``vehicle`` (uint16, the instance id of the vehicle hit, 0
elsewhere) and ``height`` (float64, the surface's z, metres; -inf where nothing).

Method: a top-down z-buffer rasterisation exact at the cell centres.  For every
triangle the centres inside its x-y bounding box are tested against its three edges
(inclusive), the surface height there is interpolated in the triangle's plane, and
each cell keeps the highest.  The static scene (everything but the moving vehicles)
is rasterised once per tile of :data:`TILE` x :data:`TILE` cells of the global lattice
and cached (:class:`BevRasteriser`); each frame crops its window from the tiles and
rasterises only the moving vehicles into it.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

TILE = 128          # cells per side of a cached tile of the static map
MAX_TILES = 512     # tiles kept per rasteriser (least recently used dropped)


def rasterise_top(xy: np.ndarray, z: np.ndarray, i0: int, j0: int, ny: int, nx: int, cell: float):
    """The cell centres of the block rows ``i0..i0+ny``, columns ``j0..j0+nx`` of the
    global lattice covered by triangles, with the surface height there.

    xy : (T, 3, 2) triangle corners x, y, metres; z : (T, 3) their heights.
    Returns (cell (M,) int64 flat index ``(i - i0) * nx + (j - j0)``, height (M,)
    float64, triangle (M,) int64) for every (cell, covering triangle) pair.
    """
    empty = (np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
    if len(xy) == 0:
        return empty
    x, y = xy[..., 0], xy[..., 1]
    # cell index ranges whose centres ((k + 0.5) cell) fall in each triangle's box
    jlo = np.maximum(np.ceil(x.min(1) / cell - 0.5), j0).astype(np.int64)
    jhi = np.minimum(np.floor(x.max(1) / cell - 0.5), j0 + nx - 1).astype(np.int64)
    ilo = np.maximum(np.ceil(y.min(1) / cell - 0.5), i0).astype(np.int64)
    ihi = np.minimum(np.floor(y.max(1) / cell - 0.5), i0 + ny - 1).astype(np.int64)
    area2 = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    nc, nr = jhi - jlo + 1, ihi - ilo + 1
    tri = np.flatnonzero((nc > 0) & (nr > 0) & (np.abs(area2) > 1e-12))  # vertical faces: no area
    if len(tri) == 0:
        return empty
    n = nc[tri] * nr[tri]
    t = np.repeat(tri, n)
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    jj = jlo[t] + k % nc[t]
    ii = ilo[t] + k // nc[t]
    px, py = (jj + 0.5) * cell, (ii + 0.5) * cell
    # barycentric weights (edge functions over twice the signed area)
    inv = 1.0 / area2[t]
    x0, y0, x1, y1, x2, y2 = x[t, 0], y[t, 0], x[t, 1], y[t, 1], x[t, 2], y[t, 2]
    w0 = ((x1 - px) * (y2 - py) - (x2 - px) * (y1 - py)) * inv
    w1 = ((x2 - px) * (y0 - py) - (x0 - px) * (y2 - py)) * inv
    w2 = 1.0 - w0 - w1
    hit = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
    t, w0, w1, w2 = t[hit], w0[hit], w1[hit], w2[hit]
    h = w0 * z[t, 0] + w1 * z[t, 1] + w2 * z[t, 2]
    return (ii[hit] - i0) * nx + (jj[hit] - j0), h, t


def _resolve(n_cells: int, cell: np.ndarray, height: np.ndarray, tri: np.ndarray):
    """Per cell the highest (height, triangle); (-inf, -1) where none covers it."""
    top = np.full(n_cells, -np.inf)
    np.maximum.at(top, cell, height)
    win = np.full(n_cells, -1, np.int64)
    best = height == top[cell]
    win[cell[best]] = tri[best]
    return top, win


class BevRasteriser:
    """BEV maps of one scene (see the module doc).  Build once per scene and cell
    size; :meth:`frame` gives the maps of a window at a time.

    scene : the Scene; cell : cell size, metres.
    """

    def __init__(self, scene, cell: float):
        self.scene, self.cell = scene, float(cell)
        fine = scene.face_fine()
        offsets = scene.face_offsets()
        vehicle_class = {c.id for c in scene.classes if c.name == "vehicle"}
        part_of_face = np.repeat(np.arange(len(scene.parts)), np.diff(offsets))
        inst = np.array([p.instance_id for p in scene.parts], np.uint16)
        is_vehicle = np.array([p.class_id in vehicle_class for p in scene.parts])
        moving = np.zeros(len(scene.parts), bool)
        moving[np.asarray(scene.moving_parts, np.int64)] = True
        tri = np.concatenate([p.vertices[p.faces] for p in scene.parts])
        static = ~moving[part_of_face]
        self._tri, self._fine = tri[static], fine[static]
        self._vehicle = np.where(is_vehicle, inst, 0).astype(np.uint16)[part_of_face[static]]
        self._lo, self._hi = self._tri[..., :2].min(1), self._tri[..., :2].max(1)
        # the moving vehicles: triangles at t = 0, per-vehicle motion from the traffic
        tr = scene.traffic
        self._mparts = np.asarray(scene.moving_parts, np.int64)
        mt = [scene.parts[p].vertices[scene.parts[p].faces] for p in self._mparts]
        self._mtri = np.concatenate(mt) if mt else np.zeros((0, 3, 3))
        self._mof = np.repeat(np.arange(len(mt)), [len(t) for t in mt]).astype(np.int64)
        self._mfine = np.concatenate([scene.parts[p].fine for p in self._mparts]) if mt else np.zeros(0, np.uint8)
        self._minst = inst[self._mparts]
        # each moving vehicle's centre (x, y, z at t = 0) and x-y reach around it, to
        # rasterise only those that reach the window
        self._mcentre = np.array([t.reshape(-1, 3).mean(0) for t in mt]).reshape(-1, 3)
        self._mreach = np.array([np.linalg.norm(t.reshape(-1, 3)[:, :2] - c[:2], axis=1).max()
                                 for t, c in zip(mt, self._mcentre)]).reshape(-1)
        self._traffic = tr
        self._tiles: OrderedDict = OrderedDict()

    def _tile(self, a: int, b: int):
        """(fine, vehicle, height) (TILE, TILE) of the static scene on tile (a, b)."""
        key = (a, b)
        if key in self._tiles:
            self._tiles.move_to_end(key)
            return self._tiles[key]
        c = self.cell
        i0, j0 = a * TILE, b * TILE
        # triangles whose box reaches the tile's centres
        sel = np.flatnonzero((self._hi[:, 0] >= (j0 + 0.5) * c) & (self._lo[:, 0] <= (j0 + TILE - 0.5) * c)
                             & (self._hi[:, 1] >= (i0 + 0.5) * c) & (self._lo[:, 1] <= (i0 + TILE - 0.5) * c))
        tri = self._tri[sel]
        cell, h, t = rasterise_top(tri[..., :2], tri[..., 2], i0, j0, TILE, TILE, c)
        top, win = _resolve(TILE * TILE, cell, h, t)
        got = win >= 0
        w = sel[np.where(got, win, 0)]
        fine = np.where(got, self._fine[w], 0).astype(np.uint8).reshape(TILE, TILE)
        veh = np.where(got, self._vehicle[w], 0).astype(np.uint16).reshape(TILE, TILE)
        out = (fine, veh, top.reshape(TILE, TILE))
        self._tiles[key] = out
        if len(self._tiles) > MAX_TILES:
            self._tiles.popitem(last=False)
        return out

    def origin(self, centre_xy, extent) -> np.ndarray:
        """(2,) float64 corner of the window of ``extent`` (x, y) metres centred on
        ``centre_xy`` (x, y), snapped to the lattice (a multiple of the cell size)."""
        c = self.cell
        lo = np.asarray(centre_xy, np.float64) - np.asarray(extent, np.float64) / 2
        return np.round(lo / c) * c

    def frame(self, origin, shape: tuple[int, int], time: float | None = None):
        """The BEV maps of the window with corner ``origin`` (x0, y0) metres (a multiple
        of the cell size) and ``shape`` (Y, X) cells at ``time`` s (None: t = 0).

        Returns (fine (Y, X) uint8, vehicle (Y, X) uint16, height (Y, X) float64)."""
        c = self.cell
        Y, X = shape
        I0, J0 = (int(round(o / c)) for o in (origin[1], origin[0]))
        fine = np.zeros((Y, X), np.uint8)
        veh = np.zeros((Y, X), np.uint16)
        top = np.full((Y, X), -np.inf)
        for a in range(I0 // TILE, (I0 + Y - 1) // TILE + 1):
            for b in range(J0 // TILE, (J0 + X - 1) // TILE + 1):
                tf, tv, th = self._tile(a, b)
                ia, ib = max(I0, a * TILE), min(I0 + Y, (a + 1) * TILE)
                ja, jb = max(J0, b * TILE), min(J0 + X, (b + 1) * TILE)
                src = (slice(ia - a * TILE, ib - a * TILE), slice(ja - b * TILE, jb - b * TILE))
                dst = (slice(ia - I0, ib - I0), slice(ja - J0, jb - J0))
                fine[dst], veh[dst], top[dst] = tf[src], tv[src], th[src]
        if len(self._mparts):
            D = np.broadcast_to(np.eye(4), (len(self._mparts), 4, 4)) if time is None else \
                self._traffic.deltas([time])[0]
            x0, y0 = (J0 + 0.5) * c, (I0 + 0.5) * c
            x1, y1 = (J0 + X - 0.5) * c, (I0 + Y - 0.5) * c
            cx = np.einsum("mij,mj->mi", D[:, :2, :3], self._mcentre) + D[:, :2, 3]   # centres at time
            r = self._mreach
            near = (cx[:, 0] + r >= x0) & (cx[:, 0] - r <= x1) & (cx[:, 1] + r >= y0) & (cx[:, 1] - r <= y1)
            idx = np.flatnonzero(near[self._mof])
            Dm = D[self._mof[idx]]
            tri = np.einsum("tij,tkj->tki", Dm[:, :3, :3], self._mtri[idx]) + Dm[:, None, :3, 3]
            lo, hi = tri[..., :2].min(1), tri[..., :2].max(1)
            keep = np.flatnonzero((hi[:, 0] >= x0) & (lo[:, 0] <= x1) & (hi[:, 1] >= y0) & (lo[:, 1] <= y1))
            tri, sel = tri[keep], idx[keep]
            if len(sel):
                cell, h, t = rasterise_top(tri[..., :2], tri[..., 2], I0, J0, Y, X, c)
                mtop, win = _resolve(Y * X, cell, h, t)
                up = (mtop > top.ravel()).reshape(Y, X)
                w = sel[np.where(win >= 0, win, 0)].reshape(Y, X)
                fine[up] = self._mfine[w[up]]
                veh[up] = self._minst[self._mof[w[up]]]
                top[up] = mtop.reshape(Y, X)[up]
        return fine, veh, top
