"""First hits of rays on triangle soups (vectorised Moller-Trumbore, NumPy, float64).

The independent reference that depth, ids and the other per-pixel truths are checked
against (tests/render, bench/render_accuracy.py): it shares no code with the
renderers.  Triangles come in groups (scene parts, or tiles of an exported mesh), each
with an axis-aligned bounding box that prunes the candidates of every ray;
trimesh's own ``ray_triangle`` intersector is too slow and memory-hungry for ~100k
long oblique rays, and Embree is not a dependency.
"""

from __future__ import annotations

import numpy as np


class TriangleCaster:
    """Nearest two-sided hit of rays on triangles grouped in boxes.

    triangles : (T, 3, 3) float64 world corners, grouped: group g is triangles
                ``first[g] : first[g] + count[g]``
    first, count : (G,) int
    lo, hi    : (G, 3) float64 bounding box of each group (a little padded)
    chunk     : rays tested at once (memory: chunk x G boxes, then the candidates)
    """

    def __init__(self, triangles: np.ndarray, first: np.ndarray, count: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray, chunk: int = 128):
        tri = np.asarray(triangles, np.float64)
        self.v0, self.e1, self.e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        self.first, self.count = np.asarray(first), np.asarray(count)
        self.lo, self.hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        self.chunk = chunk

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance along the ray in units of ``directions``, triangle index) of the
        first hit of each ray (R, 3); (inf, -1) for a miss."""
        n = len(origins)
        dist, face = np.full(n, np.inf), np.full(n, -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            for s in range(0, n, self.chunk):
                o, d = origins[s:s + self.chunk], directions[s:s + self.chunk]
                inv = 1.0 / d
                t0 = (self.lo[None] - o[:, None]) * inv[:, None]
                t1 = (self.hi[None] - o[:, None]) * inv[:, None]
                tmin = np.nanmax(np.minimum(t0, t1), axis=2)
                tmax = np.nanmin(np.maximum(t0, t1), axis=2)
                ray, group = np.nonzero(tmax >= np.maximum(tmin, 0.0))  # the ray meets the group's box
                cnt = self.count[group]
                ray = np.repeat(ray, cnt)
                f = np.repeat(self.first[group] - np.cumsum(cnt) + cnt, cnt) + np.arange(cnt.sum())
                D, S, e1, e2 = d[ray], o[ray] - self.v0[f], self.e1[f], self.e2[f]
                P = np.cross(D, e2)
                det = np.einsum("ij,ij->i", e1, P)
                ok = np.abs(det) > 1e-12
                inv_det = 1.0 / np.where(ok, det, 1.0)
                u = np.einsum("ij,ij->i", S, P) * inv_det
                Q = np.cross(S, e1)
                v = np.einsum("ij,ij->i", D, Q) * inv_det
                t = np.einsum("ij,ij->i", e2, Q) * inv_det
                hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
                ray, f, t = ray[hit], f[hit], t[hit]
                order = np.lexsort((t, ray))
                ray, f, t = ray[order], f[order], t[order]
                nearest = np.ones(len(ray), bool)
                nearest[1:] = ray[1:] != ray[:-1]
                dist[s + ray[nearest]], face[s + ray[nearest]] = t[nearest], f[nearest]
        return dist, face


def interior_mask(depth: np.ndarray, hit: np.ndarray, tolerance: float = 0.01) -> np.ndarray:
    """(H, W) bool: pixels inside a planar patch.  A plane's inverse depth is affine in
    the pixel coordinates, so a pixel is interior when its 3 x 3 neighbourhood is all
    hits and 1/z has (almost: ``tolerance`` of 1/z) no second difference along rows,
    columns and diagonals.  depth : (H, W) metres; hit : (H, W) bool."""
    H, W = depth.shape
    w = np.pad(np.where(hit, 1.0 / np.where(hit, depth, 1.0), 0.0), 1)

    def at(dr, dc):
        return w[1 + dr:1 + dr + H, 1 + dc:1 + dc + W]

    interior = hit.copy()
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a, b = at(dr, dc), at(-dr, -dc)
        interior &= (a > 0) & (b > 0) & (np.abs(a + b - 2 * w[1:-1, 1:-1]) <= tolerance * w[1:-1, 1:-1])
    return interior
