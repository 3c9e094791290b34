"""One view under every stored (corruption, intensity), next to the clean view
(the paper's Fig. 5)."""

from __future__ import annotations

import os
from pathlib import Path

from ...config import SwarmgenError
from ...corrupt import names
from ...store import load_manifest
from ..preview import default_path
from ..sheet import TileSheet, tile_size
from ..views import parse_variant, read_frame


def stored_grid(variants: dict) -> tuple[list[str], list[int]]:
    """(corruption names in stored order of the paper's first, intensities ascending) of
    a manifest's ``variants``."""
    order = {n: i for i, n in enumerate(names())}
    kinds = sorted({v["corruption"] for v in variants.values()}, key=lambda n: (order.get(n, 1 << 30), n))
    levels = sorted({int(v["intensity"]) for v in variants.values()})
    return kinds, levels


def corruptions_sheet(directory: str | os.PathLike, frame: int | None = None, drone: int = 0) -> TileSheet:
    """Rows = stored corruptions, columns = clean + each stored intensity; tile (r, 0) is
    the clean view and (r, 1 + j) the stored variant at ``levels[j]`` (blank if absent)."""
    m = load_manifest(directory)
    if not m.variants:
        raise SwarmgenError(f"{directory}: no corrupted variants stored; run `swarmgen corrupt {directory}` first")
    if not 0 <= drone < m.n_drones:
        raise SwarmgenError(f"--drone {drone} out of range: the dataset has drones 0..{m.n_drones - 1}")
    kinds, levels = stored_grid(m.variants)
    clean = read_frame(directory, frame)
    h, w = clean.rgb.shape[1:3]
    sheet = TileSheet(len(kinds), 1 + len(levels), tile_size(h, w), footer=False, row_label_width=84,
                      title=f"{Path(directory).resolve().name}: frame {clean.frame}, drone {drone} "
                            "under every stored corruption")
    for r, kind in enumerate(kinds):
        sheet.row_label(r, kind)
        sheet.put(r, 0, clean.rgb[drone], "clean")
        for j, s in enumerate(levels):
            key = f"{kind}/{s}"
            if key in m.variants:
                parse_variant(key)
                sheet.put(r, 1 + j, read_frame(directory, clean.frame, key).rgb[drone], f"{kind} intensity {s}")
            else:
                top, left = sheet.tile_origin(r, 1 + j)
                sheet.text(left + sheet.tile[1] / 2, top + sheet.tile[0] / 2, f"{key}\nnot stored",
                           ha="center", va="center", color="0.5")
    return sheet


def plot_corruptions(directory: str | os.PathLike, frame: int | None = None, drone: int = 0,
                     out: str | os.PathLike | None = None) -> Path:
    """Write the corruption sheet of one view; returns the PNG path."""
    sheet = corruptions_sheet(directory, frame, drone)
    return sheet.save(out or default_path(directory, f"corruptions-d{drone}"))
