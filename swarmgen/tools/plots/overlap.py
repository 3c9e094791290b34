"""Pairwise view overlap at one frame: the (N, N) matrix and the overlap graph.

``overlap[i, j]`` is the fraction of drone i's valid pixels whose surface point drone j
sees unoccluded (swarmgen.render.truth.visibility, from the stored depth and poses);
the caller computes it and passes arrays here, so plotting knows nothing of the
geometry.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..sheet import save_figure


def overlap_figure(overlap: np.ndarray, positions: np.ndarray, title: str = "", threshold: float = 0.25):
    """Left: the matrix (row i = what j sees of i's pixels); right: drones from above with
    a line for every pair whose mutual overlap (mean of both directions) is at least
    ``threshold``, its width and darkness growing with the overlap.

    overlap : (N, N) float in [0, 1]; positions : (N, 3) metres, world
    """
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    ov = np.asarray(overlap, np.float64)
    n = len(ov)
    fig = Figure(figsize=(10.0, 4.6), dpi=100)
    ax = fig.add_subplot(1, 2, 1)
    im = ax.imshow(ov, vmin=0.0, vmax=1.0, cmap="viridis", gid="matrix")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="fraction of i's pixels that j sees")
    ax.set_xlabel("drone j (sees)", fontsize=8)
    ax.set_ylabel("drone i (pixels of)", fontsize=8)
    off = ov[~np.eye(n, dtype=bool)]
    ax.set_title(f"overlap matrix (off-diagonal mean {off.mean() if off.size else 0:.2f})", fontsize=10)
    xy = np.asarray(positions, np.float64)[:, :2]
    xy = xy - xy.mean(axis=0)
    ax2 = fig.add_subplot(1, 2, 2)
    mutual = (ov + ov.T) / 2
    i, j = np.nonzero(np.triu(mutual >= threshold, 1))
    if len(i):
        w = mutual[i, j]
        ax2.add_collection(LineCollection(np.stack([xy[i], xy[j]], axis=1), linewidths=0.5 + 3.0 * w,
                                          colors=[(0.2, 0.2, 0.2, 0.2 + 0.8 * float(v)) for v in w], zorder=1,
                                          gid="edges"))
    ax2.scatter(xy[:, 0], xy[:, 1], s=40, color="tab:blue", zorder=2, gid="drones")
    for d, (x, y) in enumerate(xy):
        ax2.annotate(str(d), (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7)
    lim = float(np.abs(xy).max()) * 1.15 + 2.0
    ax2.set_xlim(-lim, lim)
    ax2.set_ylim(-lim, lim)
    ax2.set_aspect("equal")
    ax2.set_xlabel("east of swarm centroid (m)", fontsize=8)
    ax2.set_ylabel("north of swarm centroid (m)", fontsize=8)
    ax2.set_title(f"pairs sharing >= {threshold:.0%} of their views ({len(i)} of {n * (n - 1) // 2})", fontsize=10)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.subplots_adjust(left=0.07, right=0.97, bottom=0.12, top=0.84, wspace=0.35)
    return fig


def plot_overlap(overlap: np.ndarray, positions: np.ndarray, out: str | os.PathLike, title: str = "",
                 threshold: float = 0.25) -> Path:
    """Write :func:`overlap_figure` to the PNG ``out``; returns the path."""
    return save_figure(overlap_figure(overlap, positions, title, threshold), out)
