"""Fine class ids per pixel (pure NumPy).

A pixel's fine class is that of the face it hit (``Part.fine``, table
:data:`swarmgen.config.scene.FINE_CLASSES`); 0 (``none``) where nothing was hit.  Most
parts carry one fine class on every face (a road, a lawn, a car): their pixels need
only the instance id.  The others (a house: wall and roof; a tree: trunk and crown; a
sidewalk slab: top and kerb) are told apart at the pixel's surface point
``X = T (d K^-1 [u, v, 1])`` (world, metres) by one region test per part, built once
per scene from the part's faces (:class:`FineLookup`):

- *closed convex class*: the faces of class c are exactly the boundary of their convex
  hull (a trunk cylinder, a wall box).  A visible point lies inside that hull only on
  its boundary (a point strictly inside would sit behind the hull's own faces), so X
  is of class c iff ``max_i (n_i . X - d_i) <= tol`` over the hull's facet planes.
- *coplanar class of a convex part*: the faces of class c share one plane and no other
  face lies in it, and the part is convex (a slab's top): the part's surface meets that
  plane only in those faces, so X is of class c iff ``|n . X - d| <= tol``.
- otherwise (no such class, or more than two classes, or a moving part): the face hit
  from :func:`..faces.hit_faces`, asked for those parts' pixels only.

``tol`` = :data:`TOL_ABS` + :data:`TOL_REL` x depth covers the rendered depth's error;
a point of the other class within ``tol`` of the region (a band of that width along
the line where trunk meets crown, wall meets roof or kerb meets top) takes the
region's class.
"""

from __future__ import annotations

import numpy as np

TOL_ABS = 2e-3   # metres
TOL_REL = 1e-4   # of the depth


class FineLookup:
    """Per-scene tables from (instance id, face) to fine id.

    part        : (max instance + 1,) int64 part index of every instance id (-1 none)
    uniform     : (n_parts,) int16 the part's fine id when all its faces share one, else -1
    face_fine   : (T_total,) uint8 fine id of every face, parts concatenated
    offsets     : (n_parts + 1,) int64 each part's first face in ``face_fine``
    """

    def __init__(self, scene):
        self.face_fine = scene.face_fine()
        self.offsets = scene.face_offsets()
        self.part = np.full(max(p.instance_id for p in scene.parts) + 1, -1, np.int64)
        for i, p in enumerate(scene.parts):
            self.part[p.instance_id] = i
        self.uniform = np.full(len(scene.parts), -1, np.int16)
        for i, p in enumerate(scene.parts):
            f = np.unique(p.fine)
            if len(f) == 1:
                self.uniform[i] = f[0]
        # the most frequent fine id of each part (for a pixel whose face was not found)
        self.majority = np.array([np.bincount(p.fine).argmax() for p in scene.parts], np.uint8)
        mixed = np.flatnonzero(self.uniform < 0)
        self.mixed_instance = np.zeros(len(self.part), bool)
        self.mixed_instance[[scene.parts[i].instance_id for i in mixed]] = True
        # one region test per mixed part (-1: the faces are needed)
        moving = set(np.asarray(scene.moving_parts).tolist())
        rules = [None if i in moving else _region_rule(scene.parts[i]) for i in mixed]
        P = max([len(r[0]) for r in rules if r is not None], default=1)
        self.rule = np.full(len(scene.parts), -1, np.int64)
        self.rule_normal = np.zeros((len(mixed), P, 3))
        self.rule_offset = np.full((len(mixed), P), 1e30)  # padding planes never violated
        self.rule_in = np.zeros(len(mixed), np.uint8)
        self.rule_out = np.zeros(len(mixed), np.uint8)
        self.rule_planes = np.array([0 if r is None else len(r[0]) for r in rules], np.int64)
        self.rule_lo = np.full((len(mixed), 3), np.inf)   # the region's box (no rule: empty)
        self.rule_hi = np.full((len(mixed), 3), -np.inf)
        for k, (i, r) in enumerate(zip(mixed, rules)):
            if r is None:
                continue
            n, d, c_in, c_out, lo, hi = r
            self.rule[i] = k
            self.rule_normal[k, :len(n)], self.rule_offset[k, :len(n)] = n, d
            self.rule_in[k], self.rule_out[k] = c_in, c_out
            self.rule_lo[k], self.rule_hi[k] = lo, hi
        # regions that are their own axis-aligned box (a wall box along the axes, a
        # horizontal band): the box test is the region test
        self.rule_is_box = np.zeros(len(mixed), bool)
        for k, r in enumerate(rules):
            if r is None:
                continue
            n, d, _, _, lo, hi = r
            axis = np.argmax(np.abs(n), axis=1)
            unit = np.abs(np.abs(n[np.arange(len(n)), axis]) - 1) < 1e-9
            bound = np.where(n[np.arange(len(n)), axis] > 0, hi[axis], -lo[axis])
            band = len(n) == 2 and np.all(axis == 2)  # |z - c| <= tol: inside its face's box
            self.rule_is_box[k] = bool(np.all(unit) and np.allclose(d, bound, atol=1e-9)
                                       and (len(n) == 6 and len(set(axis.tolist())) == 3 or band))
        # per instance id (one gather per pixel): fine id (uniform or most frequent),
        # rule (-1 none), needs a region test or the face (mixed)
        self._lo32, self._hi32 = self.rule_lo.astype(np.float32), self.rule_hi.astype(np.float32)
        self._normal32 = self.rule_normal.astype(np.float32)
        self._offset32 = np.minimum(self.rule_offset, 3e38).astype(np.float32)
        # (tables over every uint16 id, so rendered ids index them directly)
        part = np.full(65536, -1, np.int64)
        part[:len(self.part)] = self.part
        known = part >= 0
        p = np.where(known, part, 0)
        self.inst_fine = np.where(known, np.where(self.uniform[p] >= 0, self.uniform[p], self.majority[p]),
                                  0).astype(np.uint8)
        self.inst_rule = np.where(known & (self.uniform[p] < 0), self.rule[p], -1).astype(np.int32)
        ruled = self.inst_rule >= 0
        # a ruled part's pixels start as the class outside its region
        self.inst_fine[ruled] = self.rule_out[self.inst_rule[ruled]]
        # the region's top (+ a margin over any tol) per id; -inf: no region test
        self.inst_top = np.full(65536, -np.inf, np.float32)
        self.inst_top[ruled] = self.rule_hi[self.inst_rule[ruled], 2] + 0.05
        self.inst_rest = known & (self.uniform[p] < 0) & (self.inst_rule < 0)
        self.any_rest = bool(self.inst_rest.any())

    def needs_faces(self, instance: np.ndarray) -> np.ndarray:
        """(...) bool: pixels whose part has more than one fine class."""
        inst = np.asarray(instance, np.int64)
        return self.mixed_instance[np.minimum(inst, len(self.part) - 1)] & (inst < len(self.part))

    def fine(self, instance: np.ndarray, face: np.ndarray | None = None) -> np.ndarray:
        """(...) uint8 fine ids of pixels with ``instance`` ids (0 = none) and, for the
        pixels of mixed parts, ``face`` (the index into the part's faces, -1 unknown;
        the part's most frequent fine id is used there, and everywhere when None)."""
        inst = np.asarray(instance, np.int64)
        part = np.where(inst < len(self.part), self.part[np.minimum(inst, len(self.part) - 1)], -1)
        known = part >= 0
        p = np.where(known, part, 0)
        uni = self.uniform[p]
        out = np.where(known, np.where(uni >= 0, uni, self.majority[p]), 0).astype(np.uint8)
        if face is not None:
            face = np.asarray(face, np.int64)
            sel = known & (uni < 0) & (face >= 0)
            out[sel] = self.face_fine[self.offsets[p[sel]] + face[sel]]
        return out

    def classify(self, instance: np.ndarray, depth: np.ndarray, world_from_camera: np.ndarray,
                 K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fine ids of N views of one frame from the rendered ids and depth.

        instance : (N, H, W) uint16; depth : (N, H, W) float32 metres;
        world_from_camera : (N, 4, 4); K : (3, 3).  Returns (fine (N, H, W) uint8, the
        pixels (N, H, W) bool whose part has no region test: their fine id here is the
        part's most frequent one, :meth:`fine` with their faces corrects it).
        """
        inst = np.asarray(instance, np.uint16)
        out = self.inst_fine[inst]
        rest = self.inst_rest[inst] if self.any_rest else np.zeros(inst.shape, bool)
        N, H, W = out.shape
        T = np.asarray(world_from_camera, np.float64)
        fx, fy, cx, cy, skew = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
        vv, uu = np.mgrid[0:H, 0:W]
        ry = (vv.ravel() - cy) / fy
        rx = (uu.ravel() - cx) / fx - skew * ry / fx
        rx32, ry32 = rx.astype(np.float32), ry.astype(np.float32)
        rel = np.float32(TOL_REL)
        for n in range(N):
            R, t = T[n, :3, :3], T[n, :3, 3]
            idn, dn = inst[n].ravel(), np.asarray(depth[n], np.float32).ravel()
            # world height of every pixel (float32 is plenty for a pre-filter with a 5 cm
            # margin): only the points at or below their region's top can be inside it
            zw = dn * (np.float32(R[2, 0]) * rx32 + np.float32(R[2, 1]) * ry32 + np.float32(R[2, 2])) \
                + np.float32(t[2])
            flat = np.flatnonzero(zw <= self.inst_top[idn] + rel * dn)
            if len(flat) == 0:
                continue
            rule = self.inst_rule[idn[flat]]
            z = dn[flat]
            tol = np.float32(TOL_ABS) + rel * z
            # world points in float32: 1e-7 of ~1 km, far below tol
            X = np.stack([rx32[flat] * z, ry32[flat] * z, z], 1) @ R.T.astype(np.float32) + t.astype(np.float32)
            lo, hi = self._lo32[rule], self._hi32[rule]
            near = np.flatnonzero(np.all((X >= lo - tol[:, None]) & (X <= hi + tol[:, None]), axis=1))
            q = rule[near]
            box = self.rule_is_box[q]  # the region is its own box: inside already
            out[n].ravel()[flat[near[box]]] = self.rule_in[q[box]]
            near, q = near[~box], q[~box]
            for k in np.unique(self.rule_planes[q]):  # rules of k planes at once
                sel = near[self.rule_planes[q] == k]
                qs = rule[sel]
                Xs = X[sel]
                nrm, off = self._normal32[qs, :k], self._offset32[qs, :k]
                gap = nrm[..., 0] * Xs[:, None, 0] + nrm[..., 1] * Xs[:, None, 1] + nrm[..., 2] * Xs[:, None, 2] - off
                inside = gap.max(1) <= tol[sel]
                out[n].ravel()[flat[sel]] = np.where(inside, self.rule_in[qs], self.rule_out[qs])
        return out, rest


def _region_rule(part):
    """(normals (P, 3), offsets (P,), class inside, class outside, box lo (3,), box
    hi (3,)) of a two-class part's region test (see the module doc; the box bounds the
    region), or None where none applies."""
    classes = np.unique(part.fine)
    if len(classes) != 2:
        return None
    tri = part.vertices[part.faces]
    count = [len(np.unique(np.round(np.c_[_planes_of(tri[part.fine == c])[:2]], 5), axis=0)) for c in classes]
    order = [(classes[0], classes[1]), (classes[1], classes[0])]
    if count[1] < count[0]:
        order.reverse()
    for c, other in order:  # the class of fewer face planes first (fewer planes to test)
        sel = part.fine == c
        rule = _closed_convex(tri[sel])
        if rule is not None:
            return rule[0], rule[1], int(c), int(other), tri[sel].reshape(-1, 3).min(0), tri[sel].reshape(-1, 3).max(0)
    if _closed_convex(tri) is not None:  # a convex part: a class in one plane of it
        for c, other in order:
            sel = part.fine == c
            rule = _coplanar(tri, sel)
            if rule is not None:
                return (rule[0], rule[1], int(c), int(other), tri[sel].reshape(-1, 3).min(0),
                        tri[sel].reshape(-1, 3).max(0))
    return None


def _planes_of(tri):
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(n, axis=1)
    ok = area > 1e-12
    n = n[ok] / area[ok, None]
    return n, np.einsum("ij,ij->i", n, tri[ok, 0]), area[ok] / 2


def _closed_convex(tri):
    """The facet planes (normals, offsets) of the convex hull of triangles ``tri``
    (T, 3, 3) when they are exactly its boundary (same area, every face on a facet),
    else None."""
    import trimesh

    with np.errstate(invalid="ignore", divide="ignore"):
        try:
            hull = trimesh.convex.convex_hull(tri.reshape(-1, 3))
        except Exception:  # qhull refuses flat or degenerate point sets: not a closed solid
            return None
        if not hull.volume > 1e-9:
            return None
    n, d, _ = _planes_of(hull.triangles)
    key = np.unique(np.c_[np.round(n, 6), np.round(d, 5)], axis=0, return_index=True)[1]
    n, d = n[np.sort(key)], d[np.sort(key)]
    fn, fd, area = _planes_of(tri)
    on = (np.abs(fn @ n.T - 1) < 1e-6) & (np.abs(fd[:, None] - d[None]) < 1e-5)   # face on a facet
    if not on.any(1).all() or abs(area.sum() - hull.area) > 1e-6 * hull.area:
        return None
    return n, d


def _coplanar(tri, sel):
    """The band planes (normals, offsets) of class faces ``sel`` of a convex part when
    they all lie in one plane that no other face lies in, else None."""
    n, d, _ = _planes_of(tri[sel])
    if len(n) == 0 or np.abs(n - n[0]).max() > 1e-6 or np.abs(d - d[0]).max() > 1e-5:
        return None
    on, od, _ = _planes_of(tri[~sel])
    if np.any((np.abs(on @ n[0] - 1) < 1e-6) & (np.abs(od - d[0]) < 1e-5)):
        return None
    return np.stack([n[0], -n[0]]), np.array([d[0], -d[0]])
