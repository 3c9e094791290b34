"""Fine class ids per pixel (pure NumPy).

A pixel's fine class is that of the face it hit (``Part.fine``, table
:data:`swarmgen.config.scene.FINE_CLASSES`); 0 (``none``) where nothing was hit.  Most
parts carry one fine class on every face (a road, a lawn, a car): their pixels need
only the instance id.  The others (a house: wall and roof; a tree: trunk and crown; a
sidewalk slab: top and kerb) are told apart at the pixel's surface point
``X = T (d K^-1 [u, v, 1])`` (world, metres) by one region test per part, built once
per scene from the part's faces (:class:`FineLookup`):

- *class of closed convex pieces*: the faces of class c split into connected pieces,
  each exactly the boundary of its convex hull (a trunk cylinder, a wall box, the
  roof slabs and rooftop units of a tower).  A visible point lies inside such a hull
  only on its boundary (a point strictly inside would sit behind the hull's own
  faces), so X is of class c iff ``max_i (n_i . X - d_i) <= tol`` over the facet
  planes of one of the hulls.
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
        # one region test per mixed part (-1: the faces are needed): a union of convex
        # components, rows first..first+count of the component tables
        moving = set(np.asarray(scene.moving_parts).tolist())
        rules = [None if i in moving else _region_rule(scene.parts[i]) for i in mixed]
        comps = [c for r in rules if r is not None for c in r[2]]
        C = max(len(comps), 1)
        P = max([len(c[0]) for c in comps], default=1)
        self.rule = np.full(len(scene.parts), -1, np.int64)
        self.rule_first = np.zeros(len(mixed), np.int64)
        self.rule_count = np.zeros(len(mixed), np.int64)
        self.rule_in = np.zeros(len(mixed), np.uint8)
        self.rule_out = np.zeros(len(mixed), np.uint8)
        self.rule_lo = np.full((len(mixed), 3), np.inf)   # the region's box (no rule: empty)
        self.rule_hi = np.full((len(mixed), 3), -np.inf)
        self.comp_normal = np.zeros((C, P, 3))
        self.comp_offset = np.full((C, P), 1e30)           # padding planes never violated
        self.comp_planes = np.zeros(C, np.int64)
        self.comp_lo = np.full((C, 3), np.inf)
        self.comp_hi = np.full((C, 3), -np.inf)
        self.comp_is_box = np.zeros(C, bool)
        row = 0
        for k, (i, r) in enumerate(zip(mixed, rules)):
            if r is None:
                continue
            c_in, c_out, parts = r
            self.rule[i] = k
            self.rule_in[k], self.rule_out[k] = c_in, c_out
            self.rule_first[k], self.rule_count[k] = row, len(parts)
            for n, d, lo, hi in parts:
                self.comp_normal[row, :len(n)], self.comp_offset[row, :len(n)] = n, d
                self.comp_planes[row], self.comp_lo[row], self.comp_hi[row] = len(n), lo, hi
                self.comp_is_box[row] = _is_box(n, d, lo, hi)
                row += 1
            self.rule_lo[k] = np.min([c[2] for c in parts], axis=0)
            self.rule_hi[k] = np.max([c[3] for c in parts], axis=0)
        self.max_count = int(self.rule_count.max(initial=0))
        self._lo32, self._hi32 = self.rule_lo.astype(np.float32), self.rule_hi.astype(np.float32)
        self._clo32, self._chi32 = self.comp_lo.astype(np.float32), self.comp_hi.astype(np.float32)
        self._normal32 = self.comp_normal.astype(np.float32)
        self._offset32 = np.minimum(self.comp_offset, 3e38).astype(np.float32)
        # per instance id (one gather per pixel; tables over every uint16 id, so rendered
        # ids index them directly): fine id (uniform, the class outside the region for a
        # ruled part, else the most frequent), rule (-1 none), region top
        part = np.full(65536, -1, np.int64)
        part[:len(self.part)] = self.part
        known = part >= 0
        p = np.where(known, part, 0)
        self.inst_fine = np.where(known, np.where(self.uniform[p] >= 0, self.uniform[p], self.majority[p]),
                                  0).astype(np.uint8)
        self.inst_rule = np.where(known & (self.uniform[p] < 0), self.rule[p], -1).astype(np.int32)
        ruled = self.inst_rule >= 0
        self.inst_fine[ruled] = self.rule_out[self.inst_rule[ruled]]
        # the region's top (+ a margin over any tol) per id; -inf: no region test
        self.inst_top = np.full(65536, -np.inf, np.float32)
        self.inst_top[ruled] = self.rule_hi[self.inst_rule[ruled], 2] + 0.05
        self.inst_bottom = np.full(65536, np.inf, np.float32)
        self.inst_bottom[ruled] = self.rule_lo[self.inst_rule[ruled], 2] - 0.05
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
            # margin): only the points between their region's bottom and top can be inside it
            zw = dn * (np.float32(R[2, 0]) * rx32 + np.float32(R[2, 1]) * ry32 + np.float32(R[2, 2])) \
                + np.float32(t[2])
            margin = rel * dn
            flat = np.flatnonzero((zw <= self.inst_top[idn] + margin) & (zw >= self.inst_bottom[idn] - margin))
            if len(flat) == 0:
                continue
            rule = self.inst_rule[idn[flat]]
            z = dn[flat]
            tol = np.float32(TOL_ABS) + rel * z
            # world points in float32: 1e-7 of ~1 km, far below tol
            X = np.stack([rx32[flat] * z, ry32[flat] * z, z], 1) @ R.T.astype(np.float32) + t.astype(np.float32)
            lo, hi = self._lo32[rule], self._hi32[rule]
            near = np.flatnonzero(np.all((X >= lo - tol[:, None]) & (X <= hi + tol[:, None]), axis=1))
            if len(near) == 0:
                continue
            q, Xn, tn = rule[near], X[near], tol[near]
            inside = np.zeros(len(near), bool)
            count = self.rule_count[q] if self.max_count > 1 else None
            sel = np.arange(len(near))
            for k in range(1 if count is None else int(count.max())):  # each part's k-th component
                if k:  # the points not inside yet whose part has a k-th component
                    sel = sel[(count[sel] > k) & ~inside[sel]]
                    if len(sel) == 0:
                        break
                comp = self.rule_first[q[sel]] + k
                Xs, ts = Xn[sel], tn[sel]
                inb = np.ones(len(sel), bool)  # a single component's box is the region's: passed
                multi = np.zeros(0, np.int64) if count is None else np.flatnonzero(count[sel] > 1)
                if len(multi):
                    cm, Xm, tm = comp[multi], Xs[multi], ts[multi][:, None]
                    inb[multi] = np.all((Xm >= self._clo32[cm] - tm) & (Xm <= self._chi32[cm] + tm), axis=1)
                box = inb & self.comp_is_box[comp]  # a component that is its own box: inside already
                inside[sel[box]] = True
                test = np.flatnonzero(inb & ~self.comp_is_box[comp])
                for pl in np.unique(self.comp_planes[comp[test]]):  # components of pl planes at once
                    t = test[self.comp_planes[comp[test]] == pl]
                    cs, Xt = comp[t], Xs[t]
                    nrm, off = self._normal32[cs, :pl], self._offset32[cs, :pl]
                    gap = (nrm[..., 0] * Xt[:, None, 0] + nrm[..., 1] * Xt[:, None, 1]
                           + nrm[..., 2] * Xt[:, None, 2] - off)
                    inside[sel[t]] = gap.max(1) <= ts[t]
            out[n].ravel()[flat[near]] = np.where(inside, self.rule_in[q], self.rule_out[q])
        return out, rest


def _region_rule(part):
    """(class inside, class outside, components [(normals (P, 3), offsets (P,), box lo
    (3,), box hi (3,)), ...]) of a two-class part's region test (see the module doc),
    or None where none applies."""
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
        comps = []
        for piece in _components(tri[sel]):
            rule = closed_convex(piece)
            if rule is None:
                break
            comps.append((rule[0], rule[1], piece.reshape(-1, 3).min(0), piece.reshape(-1, 3).max(0)))
        else:
            return int(c), int(other), comps
    if closed_convex(tri) is not None:  # a convex part: a class in one plane of it
        for c, other in order:
            sel = part.fine == c
            rule = _coplanar(tri, sel)
            if rule is not None:
                return int(c), int(other), [(rule[0], rule[1], tri[sel].reshape(-1, 3).min(0),
                                             tri[sel].reshape(-1, 3).max(0))]
    return None


def _components(tri: np.ndarray) -> list[np.ndarray]:
    """Triangles (T, 3, 3) split into connected pieces (sharing vertex positions)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    _, vid = np.unique(np.round(tri.reshape(-1, 3), 6), axis=0, return_inverse=True)
    vid = vid.ravel()
    T = len(tri)
    g = coo_matrix((np.ones(3 * T), (np.repeat(np.arange(T), 3), T + vid)), shape=(T + vid.max() + 1,) * 2)
    _, comp = connected_components(g, directed=False)
    comp = comp[:T]
    return [tri[comp == c] for c in np.unique(comp)]


def _is_box(n, d, lo, hi) -> bool:
    """Whether planes (n, d) bound exactly the axis-aligned box lo..hi (6 axis planes),
    or are a horizontal band (two opposite z planes) whose faces fill lo..hi: then the
    box test is the region test."""
    axis = np.argmax(np.abs(n), axis=1)
    unit = np.abs(np.abs(n[np.arange(len(n)), axis]) - 1) < 1e-9
    bound = np.where(n[np.arange(len(n)), axis] > 0, hi[axis], -lo[axis])
    band = len(n) == 2 and bool(np.all(axis == 2))
    return bool(np.all(unit) and np.allclose(d, bound, atol=1e-9)
                and (len(n) == 6 and len(set(axis.tolist())) == 3 or band))


def _planes_of(tri):
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(n, axis=1)
    ok = area > 1e-12
    n = n[ok] / area[ok, None]
    return n, np.einsum("ij,ij->i", n, tri[ok, 0]), area[ok] / 2


def closed_convex(tri):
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
