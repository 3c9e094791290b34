"""A sheet of image tiles placed pixel-exactly in a matplotlib figure, with labels.

Tiles are drawn with ``Figure.figimage`` (no resampling: tile pixels land unchanged in
the PNG at the offsets :meth:`TileSheet.tile_origin` reports), and matplotlib draws the
text, the depth scale bar and the class legend around them.  The figure is an Agg
``Figure`` (no pyplot, no display), and :meth:`TileSheet.save` writes the PNG
atomically.  Pixel sizes are exact: the PNG is ``width x height`` pixels.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..config import SwarmgenError
from ..store.atomic import atomic_write

DPI = 100
PAD = 4            # pixels between tiles
LABEL_H = 14       # caption line above each tile
TITLE_H = 30
FOOTER_H = 74      # depth scale bar and class legend
MIN_TILE = 128     # small views are enlarged (nearest neighbour) to at least this many pixels
MAX_TILE = 448     # large views are shrunk (area average) to at most this many pixels


def tile_size(h: int, w: int) -> tuple[int, int]:
    """(height, width) a view of h x w pixels takes on a sheet: enlarged by an integer
    factor up to MIN_TILE, or shrunk by an integer factor down to MAX_TILE."""
    m = max(h, w)
    if m < MIN_TILE:
        k = math.ceil(MIN_TILE / m)
        return h * k, w * k
    if m > MAX_TILE:
        k = math.ceil(m / MAX_TILE)
        return max(1, h // k), max(1, w // k)
    return h, w


def fit_tile(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Resize an (h, w, 3) uint8 image to ``size`` = (H, W): pixel repetition when H, W are
    integer multiples of h, w (exact), else OpenCV area averaging."""
    h, w = image.shape[:2]
    H, W = size
    if (H, W) == (h, w):
        return np.ascontiguousarray(image)
    if H % h == 0 and W % w == 0 and H // h == W // w:
        k = H // h
        return np.repeat(np.repeat(image, k, axis=0), k, axis=1)
    import cv2

    return cv2.resize(image, (W, H), interpolation=cv2.INTER_AREA)


class TileSheet:
    """``n_rows`` x ``n_cols`` tiles of ``tile`` = (H, W) pixels, with row labels on the
    left, a caption above every tile, a title, and an optional footer for a depth scale
    bar and a class legend.
    """

    def __init__(self, n_rows: int, n_cols: int, tile: tuple[int, int], title: str = "",
                 row_label_width: int = 104, footer: bool = True):
        from matplotlib.figure import Figure

        self.n_rows, self.n_cols, self.tile = n_rows, n_cols, tuple(int(t) for t in tile)
        th, tw = self.tile
        self.left = row_label_width
        self.top = TITLE_H
        self.footer = FOOTER_H if footer else 0
        self.width = self.left + n_cols * (tw + PAD) + PAD
        self.width = max(self.width, 560 if footer else 0)
        self.height = self.top + n_rows * (th + LABEL_H + PAD) + PAD + self.footer
        self.fig = Figure(figsize=(self.width / DPI, self.height / DPI), dpi=DPI)
        self.fig.patch.set_facecolor("white")
        if title:
            self.text(self.width / 2, 6, title, ha="center", va="top", fontsize=11, weight="bold")

    # ---- geometry (pixel coordinates: x from the left, y from the TOP of the PNG) ----
    def tile_origin(self, r: int, c: int) -> tuple[int, int]:
        """(top row, left column) in the PNG of tile (r, c)."""
        th, tw = self.tile
        return (self.top + r * (th + LABEL_H + PAD) + LABEL_H, self.left + PAD + c * (tw + PAD))

    def text(self, x: float, y: float, s: str, **kw):
        """Text at pixel (x from left, y from top)."""
        kw.setdefault("fontsize", 8)
        return self.fig.text(x / self.width, 1.0 - y / self.height, s, **kw)

    # ---- content ----
    def put(self, r: int, c: int, image: np.ndarray, caption: str = "") -> None:
        """Place ``image`` (h, w, 3) uint8 at tile (r, c), resized to the tile size."""
        img = fit_tile(np.asarray(image, np.uint8), self.tile)
        top, left = self.tile_origin(r, c)
        self.fig.figimage(img, xo=left, yo=self.height - top - img.shape[0], origin="upper")
        if caption:
            self.text(left + self.tile[1] / 2, top - 2, caption, ha="center", va="bottom", fontsize=7)

    def row_label(self, r: int, label: str) -> None:
        top, _ = self.tile_origin(r, 0)
        self.text(self.left - 2, top + self.tile[0] / 2, label, ha="right", va="center", fontsize=8,
                  wrap=True)

    def _footer_axes(self, x0: float, x1: float, y_top: float, h: float):
        return self.fig.add_axes([x0 / self.width, 1.0 - (y_top + h) / self.height,
                                  (x1 - x0) / self.width, h / self.height])

    def depth_bar(self, vmin: float, vmax: float, cmap: str, invalid_label: str = "white = no depth") -> None:
        """A horizontal colour bar (metres) in the left part of the footer."""
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        y = self.height - self.footer + 12
        x1 = self.left + min(0.45 * (self.width - self.left), 420)
        cax = self._footer_axes(self.left + PAD, x1, y, 14)
        bar = self.fig.colorbar(ScalarMappable(Normalize(vmin, vmax), cmap), cax=cax, orientation="horizontal")
        bar.set_label(f"depth (m); {invalid_label}", fontsize=8)
        bar.ax.tick_params(labelsize=7)

    def class_legend(self, classes: list[dict]) -> None:
        """The class palette (colour patch + name per class) in the right part of the footer."""
        from matplotlib.patches import Patch

        handles = [Patch(facecolor=np.asarray(c["color"]) / 255.0, edgecolor="black", linewidth=0.5,
                         label=f"{c['id']} {c['name']}") for c in classes]
        x0 = self.left + min(0.5 * (self.width - self.left), 440)
        anchor = (x0 / self.width, 1.0 - (self.height - self.footer + 6) / self.height)
        ncol = max(1, min(len(handles), int((self.width - x0) // 110)))
        self.fig.legend(handles=handles, loc="upper left", bbox_to_anchor=anchor, ncol=ncol, fontsize=7,
                        frameon=False, title="classes", title_fontsize=8, handlelength=1.2)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the PNG (``width x height`` pixels) atomically; return its path."""
        return save_figure(self.fig, path)


def save_figure(fig, path: str | os.PathLike) -> Path:
    """Write matplotlib figure ``fig`` as a PNG at its own size and dpi, atomically."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise SwarmgenError(f"--out {path}: pictures are written as PNG; give a path ending in .png")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as tmp:
        fig.savefig(tmp, format="png", dpi=fig.dpi, facecolor="white")
    return path
