"""Meshes of strips along centre lines: the surfaces of streets that follow curves.

A *ribbon* is the surface swept by cross offsets (metres, > 0 left) about stations along
a centre line (points (N, 2) with headings (N,) radians): a carriageway, a lawn along a
curved street; raised ribbons add vertical sides (a sidewalk and its kerbs).  Heights
are above the ground (:class:`.builder.Builder`: draped over the terrain when there is
one, where the stations and offsets then come every terrain cell).  Faces are turned up
(+z) or outward; world x east, y north, z up, metres.
"""

from __future__ import annotations

import numpy as np
import trimesh

from .builder import Builder


def left_of(hd) -> np.ndarray:
    """(..., 2) unit vectors left of the headings ``hd`` (...,) radians."""
    hd = np.asarray(hd, np.float64)
    return np.stack([-np.sin(hd), np.cos(hd)], -1)


def lattice(a0: float, a1: float, step: float) -> np.ndarray:
    """(n + 1,) evenly spaced values from a0 to a1, both included, at most ``step`` apart."""
    n = max(1, int(np.ceil(abs(a1 - a0) / step - 1e-9)))
    return np.linspace(a0, a1, n + 1)


def box_corners(c, heading, half_l, half_w) -> np.ndarray:
    """(4, 2) corners of a rectangle centred at ``c`` (2,), long axis along ``heading``."""
    t = np.array([np.cos(heading), np.sin(heading)])
    n = np.array([-t[1], t[0]])
    return np.array([c + half_l * t + half_w * n, c - half_l * t + half_w * n, c - half_l * t - half_w * n,
                     c + half_l * t - half_w * n])


def mesh_up(v3: np.ndarray, faces: np.ndarray):
    """Trimesh of ``faces`` (F, 3) on ``v3`` (V, 3), each face turned to face up (+z)."""
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    p = v3[:, :2]
    e1, e2 = p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]]
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    faces = faces[np.abs(area) > 1e-10]
    flip = (area[np.abs(area) > 1e-10] < 0)
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return trimesh.Trimesh(v3, faces.astype(np.int32), process=False)


def grid_faces(n: int, m: int) -> np.ndarray:
    """Two triangles per cell of an (n, m) vertex grid stored row-major."""
    i, j = np.meshgrid(np.arange(n - 1), np.arange(m - 1), indexing="ij")
    a = (i * m + j).ravel()
    return np.concatenate([np.stack([a, a + m, a + m + 1], 1), np.stack([a, a + m + 1, a + 1], 1)])


def walls(b: Builder, edge: np.ndarray, outward: np.ndarray, top: float, bottom: float):
    """Vertical quads along the polyline ``edge`` (N, 2) from ``bottom`` to ``top`` above
    the ground, each facing ``outward`` (N, 2) (the mean of its two ends)."""
    n = len(edge)
    zb, zt = b.heights(edge, bottom), b.heights(edge, top)
    v = np.concatenate([np.column_stack([edge, zb]), np.column_stack([edge, zt])])
    k = np.arange(n - 1)
    f = np.concatenate([np.stack([k, k + 1, n + k + 1], 1), np.stack([k, n + k + 1, n + k], 1)])
    normal = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])[:, :2]
    out = (outward[k] + outward[k + 1]) / 2
    flip = np.concatenate([(normal[:len(k)] * out).sum(1), (normal[len(k):] * out).sum(1)]) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    return trimesh.Trimesh(v, f.astype(np.int32), process=False)


def concat(meshes) -> trimesh.Trimesh:
    """One mesh of ``meshes`` (their faces in order)."""
    return trimesh.util.concatenate(meshes)


def outline(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Closed polygon (K, 2) of a ribbon from its left and right edges (N, 2)."""
    return np.concatenate([left, right[::-1]])


def ribbon(b: Builder, xy: np.ndarray, hd: np.ndarray, offsets: np.ndarray, dz: float):
    """Upward mesh over the ribbon swept by ``offsets`` (M,) metres left of the stations
    ``xy`` (N, 2) with headings ``hd`` (N,), ``dz`` above the ground (vertices on it)."""
    P = xy[:, None, :] + np.asarray(offsets)[None, :, None] * left_of(hd)[:, None, :]
    v = P.reshape(-1, 2)
    return mesh_up(np.column_stack([v, b.heights(v, dz)]), grid_faces(len(xy), len(offsets)))


def raised_ribbon(b: Builder, xy, hd, offsets, top: float, caps: bool = False):
    """A ribbon raised to ``top`` (a sidewalk) with vertical sides along both edges from
    the ground (on terrain 0.3 m below it) and, with ``caps``, across both ends."""
    bottom = 0.0 if b.terrain is None else -0.3
    lf = left_of(hd)
    sign = 1.0 if offsets[-1] > offsets[0] else -1.0
    parts = [ribbon(b, xy, hd, offsets, top),
             walls(b, xy + offsets[0] * lf, -sign * lf, top, bottom),
             walls(b, xy + offsets[-1] * lf, sign * lf, top, bottom)]
    if caps:
        for i, out in ((0, -1.0), (-1, 1.0)):
            t = np.array([np.cos(hd[i]), np.sin(hd[i])])
            e = xy[i] + np.asarray(offsets)[:, None] * lf[i]
            parts.append(walls(b, e, np.tile(out * t, (len(e), 1)), top, bottom))
    return concat(parts)


def raised_rect(b: Builder, x0, y0, x1, y1, top: float):
    """An axis-aligned raised rectangle (a sidewalk corner) with sides all round."""
    x0, x1 = min(x0, x1), max(x0, x1)
    y0, y1 = min(y0, y1), max(y0, y1)
    xs = lattice(x0, x1, b.cell) if b.terrain is not None else np.array([x0, x1])
    xy = np.column_stack([xs, np.full(len(xs), (y0 + y1) / 2)])
    half = (y1 - y0) / 2
    across = lattice(-half, half, b.cell) if b.terrain is not None else np.array([-half, half])
    return raised_ribbon(b, xy, np.zeros(len(xs)), across, top, caps=True)


__all__ = ["box_corners", "concat", "grid_faces", "lattice", "left_of", "mesh_up", "outline", "raised_rect",
           "raised_ribbon", "ribbon", "walls"]
