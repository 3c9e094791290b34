"""Terrain: a seeded smooth height field under the map, and meshes that follow it.

The field is a sum of K isotropic Gaussian hills and hollows (pure NumPy, C-infinity
smooth), faded to 0 towards the map's edge so that the map meets the flat fields
beyond it, and scaled so its range over the map is the configured relief::

    h(x, y) = gain * fade(x, y) * sum_k a_k exp(-|(x, y) - c_k|^2 / (2 s_k^2))

World frame as in :mod:`.model` (x east, y north, z up, metres); ``h`` is the height
of the ground above the datum z = 0 (negative in hollows).  Everything a generator lays
on the ground is then offset from ``h``: :func:`draped_grid` builds an upward-facing
grid mesh at ``h + dz`` over a rectangle, :func:`draped_slab` a raised slab (top at
``h + top``, rim down to ``h + bottom``), :func:`terrain_tiles` the ground itself in
tiles of a few hundred triangles (the per-pixel truths test each part's face planes
per part, so one huge part would be slow).

The terrain of a scene is drawn by :func:`scene_terrain` from a jumped copy of the
scene's generator (PCG64 ``jumped``), which leaves the generator's own stream
untouched: a hilly scene has the same roads, lots and buildings as the flat scene of
the same seed, and anyone holding the scene's seed rebuilds the same field.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

#: evaluate the field on at most this many points at a time (memory: points * hills floats)
_CHUNK = 1 << 16


@dataclass(frozen=True, eq=False)
class Terrain:
    """A height field (see the module doc).

    centres : (K, 2) float64 hill centres, metres, world
    sigma   : (K,) float64 hill radii (Gaussian standard deviation), metres
    amp     : (K,) float64 signed hill amplitudes (already multiplied by the gain), metres
    bounds  : (4,) float64 map rectangle (x0, y0, x1, y1), metres
    fade    : width of the band along the map edge over which h goes to 0, metres
    """

    centres: np.ndarray
    sigma: np.ndarray
    amp: np.ndarray
    bounds: np.ndarray
    fade: float

    def _fade(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(...,) smoothstep of the distance to the nearest map edge over ``fade`` metres."""
        x0, y0, x1, y1 = self.bounds

        def s(d):
            u = np.clip(d / self.fade, 0.0, 1.0)
            return u * u * (3.0 - 2.0 * u)

        return s(np.minimum(x - x0, x1 - x)) * s(np.minimum(y - y0, y1 - y))

    def _raw(self, xy: np.ndarray) -> np.ndarray:
        flat = xy.reshape(-1, 2)
        out = np.empty(len(flat))
        inv = 1.0 / (2.0 * self.sigma ** 2)
        c2 = (self.centres ** 2).sum(1)
        for i in range(0, len(flat), _CHUNK):
            p = flat[i:i + _CHUNK]
            # |p - c|^2 = |p|^2 + |c|^2 - 2 p.c  (metres^2, >= 0 up to rounding)
            d2 = np.maximum((p ** 2).sum(1)[:, None] + c2[None] - 2.0 * (p @ self.centres.T), 0.0)  # (n, K)
            out[i:i + _CHUNK] = np.exp(-d2 * inv) @ self.amp
        return out.reshape(xy.shape[:-1])

    def height(self, xy) -> np.ndarray:
        """Ground height above the datum at ``xy`` (..., 2) world metres -> (...,) float64 metres."""
        xy = np.asarray(xy, np.float64)
        return self._raw(xy) * self._fade(xy[..., 0], xy[..., 1])

    def sampled(self, res: float = 1.0) -> "GridGround":
        """This field sampled every ``res`` metres over the map and interpolated
        bilinearly (off by at most ~curvature * res^2 / 8: millimetres at 1 m), for
        callers that evaluate it at very many points (the shadow bake)."""
        x0, y0, x1, y1 = self.bounds
        xs = np.arange(x0, x1 + res, res)
        ys = np.arange(y0, y1 + res, res)
        X, Y = np.meshgrid(xs, ys)
        return GridGround(float(xs[0]), float(ys[0]), res, self.height(np.stack([X, Y], -1)))

    def gradient(self, xy, step: float = 0.05) -> np.ndarray:
        """(..., 2) slope (dh/dx, dh/dy) at ``xy`` (..., 2) metres (central differences)."""
        xy = np.asarray(xy, np.float64)
        ex, ey = np.array([step, 0.0]), np.array([0.0, step])
        return np.stack([(self.height(xy + ex) - self.height(xy - ex)) / (2 * step),
                         (self.height(xy + ey) - self.height(xy - ey)) / (2 * step)], axis=-1)

    def follow(self, vertices: np.ndarray) -> np.ndarray:
        """(V, 3) vertices with the field's height at each vertex's (x, y) added to z."""
        v = np.array(vertices, np.float64)
        v[:, 2] += self.height(v[:, :2])
        return v


@dataclass(frozen=True, eq=False)
class GridGround:
    """A height field given on a grid: ``grid`` (ny, nx) float64 metres at x = x0 + i * res,
    y = y0 + j * res; bilinear between samples, the edge value beyond the grid."""

    x0: float
    y0: float
    res: float
    grid: np.ndarray

    def height(self, xy) -> np.ndarray:
        """(..., 2) metres -> (...,) float64 metres."""
        xy = np.asarray(xy, np.float64)
        ny, nx = self.grid.shape
        u = np.clip((xy[..., 0] - self.x0) / self.res, 0, nx - 1 - 1e-9)
        v = np.clip((xy[..., 1] - self.y0) / self.res, 0, ny - 1 - 1e-9)
        i, j = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        fu, fv = u - i, v - j
        g = self.grid
        return ((g[j, i] * (1 - fu) + g[j, i + 1] * fu) * (1 - fv)
                + (g[j + 1, i] * (1 - fu) + g[j + 1, i + 1] * fu) * fv)


class FlatGround:
    """The flat map's ground (h = 0 everywhere), for callers that need a height field
    whatever the scene (``plan_flight(..., ground=...)``)."""

    def height(self, xy) -> np.ndarray:
        """(..., 2) metres -> (...,) zeros."""
        return np.zeros(np.shape(xy)[:-1])


FLAT = FlatGround()


def scene_ground(scene):
    """The height field of a built scene (a :class:`Terrain`) or :data:`FLAT` when its
    map is flat (its baked-shadow record holds the terrain it was laid on)."""
    t = getattr(scene.bake, "terrain", None)
    return FLAT if t is None else t


def make_terrain(relief: float, scale: float, bounds, rng: np.random.Generator,
                 fade: float | None = None) -> Terrain:
    """A field of range ``relief`` metres over the map ``bounds`` (x0, y0, x1, y1),
    hills of radius about ``scale`` metres (0.5 .. 1 x scale), drawn from ``rng``.

    Hill centres cover the map grown by ``scale`` on each side, two per scale x scale
    cell; amplitudes are standard normal, then one gain makes max - min of h over a
    64 x 64 grid of the map equal ``relief``.  ``fade`` (default min(scale, side / 4)).
    """
    x0, y0, x1, y1 = map(float, bounds)
    lo, hi = np.array([x0 - scale, y0 - scale]), np.array([x1 + scale, y1 + scale])
    k = max(4, int(np.ceil(2 * np.prod(hi - lo) / scale ** 2)))
    centres = rng.uniform(lo, hi, (k, 2))
    sigma = scale * rng.uniform(0.5, 1.0, k)
    amp = rng.normal(0.0, 1.0, k)
    fade = float(fade if fade is not None else min(scale, min(x1 - x0, y1 - y0) / 4))
    t = Terrain(centres, sigma, amp, np.array([x0, y0, x1, y1]), fade)
    g = np.stack(np.meshgrid(np.linspace(x0, x1, 64), np.linspace(y0, y1, 64)), -1)
    h = t.height(g)
    gain = relief / max(float(h.max() - h.min()), 1e-9)
    return Terrain(centres, sigma, amp * gain, t.bounds, fade)


def scene_terrain(tc, bounds, rng: np.random.Generator) -> Terrain | None:
    """The terrain of a scene whose generator is ``rng`` (see the module doc), from the
    ``terrain:`` config ``tc`` (:class:`~swarmgen.config.scene.TerrainConfig`); None
    when its relief is 0 (the flat map).  Does not advance ``rng``."""
    if tc.relief == 0:
        return None
    sub = np.random.Generator(rng.bit_generator.jumped())
    return make_terrain(tc.relief, tc.scale, bounds, sub)


def _lattice(a0: float, a1: float, cell: float) -> np.ndarray:
    """Points from a0 to a1 inclusive, evenly spaced at most ``cell`` apart."""
    n = max(1, int(np.ceil((a1 - a0) / cell - 1e-9)))
    return np.linspace(a0, a1, n + 1)


def _grid_faces(nx: int, ny: int) -> np.ndarray:
    """(2 * nx * ny, 3) int32 counter-clockwise (seen from +z) triangles of a
    (ny + 1) x (nx + 1) vertex grid stored row-major (y rows, x columns)."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    a = (j * (nx + 1) + i).ravel()
    b, c, d = a + 1, a + nx + 2, a + nx + 1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int32)


def draped_grid(terrain: Terrain, x0, y0, x1, y1, dz: float, cell: float = 4.0) -> trimesh.Trimesh:
    """Upward-facing mesh over the rectangle [x0, x1] x [y0, y1] (metres) at height
    h + ``dz``, vertices on a grid at most ``cell`` metres apart (2 triangles a cell)."""
    xs, ys = _lattice(x0, x1, cell), _lattice(y0, y1, cell)
    X, Y = np.meshgrid(xs, ys)
    xy = np.stack([X.ravel(), Y.ravel()], 1)
    v = np.column_stack([xy, terrain.height(xy) + dz])
    return trimesh.Trimesh(v, _grid_faces(len(xs) - 1, len(ys) - 1), process=False)


def draped_slab(terrain: Terrain, x0, y0, x1, y1, bottom: float, top: float,
                cell: float = 4.0, ring: float | None = None) -> trimesh.Trimesh:
    """A slab over [x0, x1] x [y0, y1] following the ground: top face at h + ``top``,
    a vertical rim from h + ``bottom`` up to it (facing outwards), no underside (it
    lies under the ground).  ``ring`` (metres): the top only within that distance of
    the rim (a frame; for a slab whose middle other surfaces cover).  Metres."""
    xs, ys = _lattice(x0, x1, cell), _lattice(y0, y1, cell)
    if ring is not None and 2 * ring < min(x1 - x0, y1 - y0):
        strips = [(x0, y0, x1, y0 + ring), (x0, y1 - ring, x1, y1), (x0, y0 + ring, x0 + ring, y1 - ring),
                  (x1 - ring, y0 + ring, x1, y1 - ring)]
        top_mesh = trimesh.util.concatenate([draped_grid(terrain, *r, top, cell) for r in strips])
    else:
        top_mesh = draped_grid(terrain, x0, y0, x1, y1, top, cell)
    # rim: the boundary walked counter-clockwise (seen from +z), so outward faces are
    # (lower k, lower k+1, upper k+1) and (lower k, upper k+1, upper k)
    ring = np.concatenate([np.column_stack([xs, np.full_like(xs, y0)])[:-1],
                           np.column_stack([np.full_like(ys, x1), ys])[:-1],
                           np.column_stack([xs[::-1], np.full_like(xs, y1)])[:-1],
                           np.column_stack([np.full_like(ys, x0), ys[::-1]])[:-1]])
    n = len(ring)
    h = terrain.height(ring)
    lower = np.column_stack([ring, h + bottom])
    upper = np.column_stack([ring, h + top])
    k = np.arange(n)
    k1 = (k + 1) % n
    rim = np.concatenate([np.stack([k, k1, n + k1], 1), np.stack([k, n + k1, n + k], 1)])
    v = np.concatenate([top_mesh.vertices, lower, upper])
    f = np.concatenate([top_mesh.faces, rim + len(top_mesh.vertices)]).astype(np.int32)
    return trimesh.Trimesh(v, f, process=False)


def terrain_tiles(terrain: Terrain, x0, y0, x1, y1, dz: float = 0.0, cell: float = 4.0,
                  tile: int = 10) -> list[tuple[tuple[int, int], trimesh.Trimesh]]:
    """The ground over [x0, x1] x [y0, y1] at h + ``dz`` as tiles of at most
    ``tile`` x ``tile`` cells (2 * tile^2 triangles), each ((column, row), mesh)."""
    xs, ys = _lattice(x0, x1, cell), _lattice(y0, y1, cell)
    out = []
    for r, j in enumerate(range(0, len(ys) - 1, tile)):
        for c, i in enumerate(range(0, len(xs) - 1, tile)):
            tx, ty = xs[i:i + tile + 1], ys[j:j + tile + 1]
            out.append(((c, r), draped_grid(terrain, tx[0], ty[0], tx[-1], ty[-1], dz,
                                            cell=float(max(np.diff(tx).max(), np.diff(ty).max())) + 1e-9)))
    return out
