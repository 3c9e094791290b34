"""Procedural textures: a swatch atlas for objects and a painted ground map.

Texture coordinates follow the OpenGL/glTF convention used by trimesh: u to the
right, v up, so image row 0 is v = 1.  Noise is multi-octave value noise made by
upsampling seeded random grids with OpenCV (no library ships seeded value noise for
NumPy arrays; this is a few lines).
"""

from __future__ import annotations

import cv2
import numpy as np

SWATCH = 128  # pixels per swatch side
MARGIN = 4  # pixels kept free at swatch borders (mipmap bleeding)
TEXELS_PER_METRE = 20.0

# Base colours (RGB 0..255) per material kind; variants are drawn from these lists.
PALETTE = {
    "wall": [(236, 228, 210), (214, 200, 170), (190, 196, 200), (240, 240, 235), (176, 98, 74),
             (200, 170, 140), (160, 170, 150), (222, 210, 180), (150, 120, 100), (205, 215, 225)],
    "roof": [(70, 70, 75), (110, 75, 60), (150, 70, 50), (80, 90, 110), (60, 80, 60), (120, 115, 110)],
    "flatroof": [(120, 120, 118), (95, 95, 100), (140, 135, 125)],
    "window": [(40, 55, 70)],
    "foliage": [(56, 110, 40), (74, 124, 50), (92, 132, 58), (46, 94, 48), (110, 140, 60)],
    "conifer": [(34, 72, 40), (44, 84, 46), (30, 64, 36)],
    "trunk": [(96, 70, 48), (80, 60, 44)],
    "hedge": [(50, 100, 44), (40, 86, 40)],
    "paint": [(235, 235, 235), (25, 25, 28), (170, 172, 176), (160, 30, 30), (30, 60, 140),
              (90, 92, 96), (30, 80, 50), (220, 180, 40), (120, 20, 30)],
    "glass": [(30, 40, 50)],
    "tyre": [(20, 20, 20)],
    "cargo": [(240, 240, 240), (230, 120, 30), (200, 200, 190), (60, 90, 160)],
    "field": [(112, 120, 74)],
    # foundations, porch floors and posts (terrain and building variety, docs/terrain.md)
    "plinth": [(150, 146, 138)],
    "post": [(225, 222, 214)],
}

#: varied material kinds (NeighborhoodConfig.varied_materials): kind -> (palette it
#: jitters, number of variants).  Variant v's colour and pattern come from a generator
#: seeded by (kind, v) alone, so a swatch looks the same whichever scene allocates it.
VARIED = {"wall_v": ("wall", 64), "roof_v": ("roof", 48), "flatroof_v": ("flatroof", 16)}


def value_noise(shape: tuple[int, int], rng: np.random.Generator, octaves=(4, 16, 64),
                weights=(0.5, 0.3, 0.2)) -> np.ndarray:
    """Smooth noise in [-1, 1] of ``shape`` (H, W): a weighted sum of random grids of
    ``octaves`` cells per side, bicubic-upsampled.  float32."""
    h, w = shape
    out = np.zeros(shape, np.float32)
    for cells, wgt in zip(octaves, weights):
        ch = max(2, int(round(cells * h / max(h, w))))
        cw = max(2, int(round(cells * w / max(h, w))))
        grid = rng.uniform(-1, 1, (ch, cw)).astype(np.float32)
        out += wgt * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
    return np.clip(out / sum(weights), -1, 1)


def _varied_swatch(kind: str, variant: int, rng: np.random.Generator) -> np.ndarray:
    """(SWATCH, SWATCH, 3) float32 RGB of varied swatch ``variant`` of ``kind``
    (:data:`VARIED`): a palette colour jittered in brightness and tint, and a pattern
    with per-variant parameters (walls: window grid spacing, size, rows, sills and
    siding; roofs: shingle course height, stagger, streaks; flat roofs: membrane seams
    and gravel).  Shape and colour come from the (kind, variant) generator, the fine
    noise from ``rng``."""
    base_kind, _ = VARIED[kind]
    g = np.random.default_rng([sum(map(ord, kind)), variant])
    pal = PALETTE[base_kind]
    base = np.array(pal[variant % len(pal)], np.float32)
    base = base * g.uniform(0.8, 1.15) + g.normal(0, 10, 3)
    s = SWATCH
    n = value_noise((s, s), rng, octaves=(4, 16, 64))
    y = np.arange(s)[:, None] * np.ones((1, s))
    x = np.ones((s, 1)) * np.arange(s)[None, :]
    if base_kind == "wall":
        siding = int(g.integers(5, 12))
        pat = 1 + 0.05 * n - g.uniform(0.0, 0.1) * ((y % siding) < 1)
        px, py = int(g.integers(24, 64)), int(g.integers(40, 72))  # window pitch, texels
        ww, wh = int(px * g.uniform(0.25, 0.6)), int(py * g.uniform(0.3, 0.6))
        x0, y0 = int(g.integers(2, max(3, px - ww))), int(g.integers(4, max(5, py - wh)))
        win = ((x % px) >= x0) & ((x % px) < x0 + ww) & ((y % py) >= y0) & ((y % py) < y0 + wh)
        glass = np.array([40, 55, 70], np.float32) * g.uniform(0.7, 1.4)
        sill = ((x % px) >= x0 - 1) & ((x % px) < x0 + ww + 1) & ((y % py) == y0 + wh)
        img = pat[..., None] * base
        img[sill] = np.minimum(base * 1.25 + 20, 255)
        if g.uniform() < 0.5:  # mullions
            mull = win & (((x % px) - x0) == ww // 2)
            img[mull] = base * 1.1
            win &= ~mull
        img[win] = glass * (1 + 0.1 * n[win, None])
        return img
    if base_kind == "roof":
        course = int(g.integers(5, 11))
        stagger = int(g.integers(6, 22))
        row = (y // course).astype(int)
        joint = ((x + (stagger // 2) * (row % 2)) % stagger) < 1
        streak = value_noise((s, s), g, octaves=(2, 6), weights=(0.6, 0.4))
        pat = 1 + 0.12 * n - g.uniform(0.1, 0.25) * ((y % course) < 1) - 0.1 * joint + 0.12 * streak
        return pat[..., None] * base
    seam = int(g.integers(16, 48))  # flat roofs: membrane strips and gravel
    gravel = value_noise((s, s), rng, octaves=(48, 128), weights=(0.5, 0.5))
    pat = 1 + 0.08 * n + g.uniform(0.05, 0.2) * gravel - 0.12 * ((x % seam) < 1)
    return pat[..., None] * base


def _pattern(kind: str, rng: np.random.Generator) -> np.ndarray:
    """(SWATCH, SWATCH) float32 multiplicative pattern around 1 for a material kind."""
    s = SWATCH
    n = value_noise((s, s), rng, octaves=(4, 16, 64))
    y = np.arange(s)[:, None] * np.ones((1, s))
    x = np.ones((s, 1)) * np.arange(s)[None, :]
    if kind == "wall":  # siding lines and two rows of windows
        pat = 1 + 0.05 * n - 0.08 * ((y % 8) < 1)
        win = ((x % 42) > 12) & ((x % 42) < 30) & (((y % 64) > 14) & ((y % 64) < 38))
        pat = np.where(win, 0.35, pat)
    elif kind == "roof":  # shingle rows with staggered joints
        row = (y // 7).astype(int)
        joint = ((x + 9 * (row % 2)) % 18) < 1
        pat = 1 + 0.12 * n - 0.18 * ((y % 7) < 1) - 0.1 * joint
    elif kind in ("foliage", "conifer", "hedge"):
        fine = value_noise((s, s), rng, octaves=(32, 96), weights=(0.5, 0.5))
        pat = 1 + 0.18 * n + 0.22 * fine
    elif kind == "paint":
        pat = 1 + 0.03 * n
    else:
        pat = 1 + 0.1 * n
    return pat.astype(np.float32)


class Atlas:
    """A grid of material swatches in one texture; parts get per-face UVs into them.

    Allocation (:meth:`swatch`) only reserves a slot, so geometry can be built before
    the image is painted by :meth:`image`.
    """

    def __init__(self, columns: int = 16):
        self.columns = columns
        self.keys: list[tuple[str, int]] = []
        self._index: dict[tuple[str, int], int] = {}

    def swatch(self, kind: str, variant: int = 0) -> int:
        """Index of the swatch of material ``kind`` and colour ``variant``."""
        key = (kind, variant % (VARIED[kind][1] if kind in VARIED else len(PALETTE[kind])))
        if key not in self._index:
            self._index[key] = len(self.keys)
            self.keys.append(key)
        return self._index[key]

    @property
    def shape(self) -> tuple[int, int]:
        rows = max(1, -(-len(self.keys) // self.columns))
        return rows * SWATCH, self.columns * SWATCH

    def face_uv(self, tri: np.ndarray, normals: np.ndarray, swatch: np.ndarray) -> np.ndarray:
        """Per-corner UVs placing each face inside its swatch at TEXELS_PER_METRE.

        tri     : (T, 3, 3) float64 corner positions, metres
        normals : (T, 3) face normals
        swatch  : (T,) int swatch index per face
        Returns (T, 3, 2) float32 UV.  Faces are projected on the plane of their
        dominant normal axis; faces larger than a swatch are scaled down to fit.
        """
        axis = np.abs(normals).argmax(axis=1)
        keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # (T, 2) coordinates kept
        flat = np.take_along_axis(tri, keep[:, None, :], axis=2) * TEXELS_PER_METRE
        flat -= flat.min(axis=1, keepdims=True)
        extent = flat.max(axis=(1, 2))
        room = SWATCH - 2 * MARGIN
        flat *= np.minimum(1.0, room / np.maximum(extent, 1e-9))[:, None, None]
        h, w = self.shape
        col, row = swatch % self.columns, swatch // self.columns
        px = flat[..., 0] + (col * SWATCH + MARGIN)[:, None]
        py = flat[..., 1] + (row * SWATCH + MARGIN)[:, None]
        return np.stack([px / w, 1.0 - py / h], axis=-1).astype(np.float32)

    def image(self, rng: np.random.Generator) -> np.ndarray:
        """Paint every allocated swatch; (H, W, 3) uint8."""
        h, w = self.shape
        img = np.zeros((h, w, 3), np.float32)
        for i, (kind, variant) in enumerate(self.keys):
            r, c = divmod(i, self.columns)
            if kind in VARIED:
                img[r * SWATCH:(r + 1) * SWATCH, c * SWATCH:(c + 1) * SWATCH] = _varied_swatch(kind, variant, rng)
                continue
            base = np.array(PALETTE[kind][variant], np.float32)
            img[r * SWATCH:(r + 1) * SWATCH, c * SWATCH:(c + 1) * SWATCH] = (
                _pattern(kind, rng)[..., None] * base)
        return np.clip(img, 0, 255).astype(np.uint8)


class GroundMap:
    """A top-down painted texture of the whole map, sampled by world (x, y).

    Pixel (row, col) covers x in [x0 + col*res, x0 + (col+1)*res] and y from the top
    (north) edge down, so uv = ((x - x0)/width, (y - y0)/height).
    """

    def __init__(self, x0: float, y0: float, width: float, height: float, res: float):
        self.x0, self.y0, self.width, self.height = x0, y0, width, height
        self.res = res
        self.shape = (int(np.ceil(height / res)), int(np.ceil(width / res)))
        self.img = np.zeros(self.shape + (3,), np.float32)

    def uv(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) world metres -> (..., 2) float32 texture coordinates."""
        return np.stack([(xy[..., 0] - self.x0) / self.width,
                         (xy[..., 1] - self.y0) / self.height], axis=-1).astype(np.float32)

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) world metres -> (..., 2) float pixel (col, row) coordinates."""
        return np.stack([(xy[..., 0] - self.x0) / self.res,
                         (self.y0 + self.height - xy[..., 1]) / self.res], axis=-1)

    def fill_polygon(self, corners_xy: np.ndarray, color, rng: np.random.Generator | None = None,
                     noise: float = 0.0) -> None:
        """Paint a convex polygon (K, 2) world metres with an RGB colour (+ value noise)."""
        px = self.to_px(np.asarray(corners_xy, float))
        h, w = self.shape
        c0, r0 = np.clip(np.floor(px.min(0)).astype(int) - 1, 0, (w, h))
        c1, r1 = np.clip(np.ceil(px.max(0)).astype(int) + 2, 0, (w, h))
        if c1 <= c0 or r1 <= r0:
            return
        # rasterise inside the polygon's bounding window only (the map is large)
        pts = np.round((px - (c0, r0)) * 16).astype(np.int32)
        mask = np.zeros((r1 - r0, c1 - c0), np.uint8)
        cv2.fillConvexPoly(mask, pts, 1, lineType=cv2.LINE_8, shift=4)
        sel = mask.astype(bool)
        win = self.img[r0:r1, c0:c1]
        col = np.asarray(color, np.float32)
        if noise and rng is not None:
            n = value_noise(sel.shape, rng, octaves=(3, 12, 48))
            win[sel] = col * (1 + noise * n[sel, None])
        else:
            win[sel] = col

    def fill_rect(self, x0, y0, x1, y1, color, rng=None, noise=0.0) -> None:
        self.fill_polygon(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), color, rng, noise)

    def shade(self, factor: np.ndarray) -> None:
        """Multiply by a (H, W) float factor (baked lighting)."""
        self.img *= factor[..., None]

    def image(self) -> np.ndarray:
        return np.clip(self.img, 0, 255).astype(np.uint8)
