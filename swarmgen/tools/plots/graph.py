"""Communication graphs at one frame: drones and the edges within a distance threshold
(the paper's Fig. 1), one panel per threshold, mean degree in each title."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import numpy as np

from ...config import SwarmgenError
from ...store import load_manifest
from ..preview import default_path
from ..sheet import save_figure
from ..views import default_frame, read_poses


def _graph_module():
    """swarmgen.data.graph (pure NumPy) without importing the swarmgen.data package,
    whose __init__ imports torch (seconds) -- the plot needs only radius_graph."""
    if "swarmgen.data.graph" in sys.modules:
        return sys.modules["swarmgen.data.graph"]
    name = "_swarmgen_data_graph_numpy"
    if name not in sys.modules:
        path = Path(__file__).resolve().parents[2] / "data" / "graph.py"
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[name] = module
    return sys.modules[name]


def radius_graph(positions: np.ndarray, threshold: float) -> np.ndarray:
    """Directed edges (2, E) j -> i for drones within ``threshold`` metres (the loader's graph)."""
    return _graph_module().radius_graph(positions, threshold)


def mean_degree(positions: np.ndarray, threshold: float) -> float:
    """Mean number of neighbours within ``threshold`` metres (= directed edges / drones).

    positions : (N, 3) metres, or (F, N, 3) for the mean over frames.
    """
    p = np.asarray(positions, np.float64)
    if p.ndim == 3:
        return float(np.mean([mean_degree(q, threshold) for q in p]))
    return radius_graph(p, threshold).shape[1] / len(p)


def graph_figure(positions: np.ndarray, thresholds: list[float], title: str = "",
                 flight_degree: list[float] | None = None):
    """One panel per threshold: drones (N, 3) world metres seen from above, an edge for
    every pair within the threshold, title ``"<t> m: mean degree <k>"``."""
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    p = np.asarray(positions, np.float64)
    xy = p[:, :2] - p[:, :2].mean(axis=0)
    n = len(thresholds)
    fig = Figure(figsize=(4.2 * n + 0.6, 4.8), dpi=100)
    lim = float(np.abs(xy).max()) * 1.15 + 2.0
    for k, thr in enumerate(thresholds):
        ax = fig.add_subplot(1, n, k + 1)
        e = radius_graph(p, thr)
        pairs = e[:, e[0] < e[1]]  # each undirected link once
        ax.add_collection(LineCollection(np.stack([xy[pairs[0]], xy[pairs[1]]], axis=1), colors="tab:gray",
                                         linewidths=1.0, zorder=1, gid="edges"))
        ax.scatter(xy[:, 0], xy[:, 1], s=40, color="tab:blue", zorder=2, gid="drones")
        for d, (x, y) in enumerate(xy):
            ax.annotate(str(d), (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xlabel("east of swarm centroid (m)", fontsize=8)
        if k == 0:
            ax.set_ylabel("north of swarm centroid (m)", fontsize=8)
        sub = f"{thr:g} m: mean degree {e.shape[1] / len(p):.2f}"
        if flight_degree is not None:
            sub += f"\n(whole flight: {flight_degree[k]:.2f})"
        ax.set_title(sub, fontsize=10)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.12, top=0.8, wspace=0.25)
    return fig


def plot_graph(directory: str | os.PathLike, thresholds: list[float] = (25.0,), frame: int | None = None,
               out: str | os.PathLike | None = None) -> Path:
    """Write the communication graphs of ``frame`` (default: a middle frame) at each
    threshold (metres); returns the PNG path."""
    thresholds = [float(t) for t in thresholds]
    if not thresholds or any(not (t > 0) for t in thresholds):
        raise SwarmgenError(f"--threshold: give positive distances in metres, got {thresholds}")
    m = load_manifest(directory)
    poses = read_poses(directory)
    if frame is None:
        frame = default_frame(m)
    hit = np.nonzero(poses["frame_index"] == frame)[0]
    if not 0 <= frame < m.n_frames:
        raise SwarmgenError(f"--frame {frame} out of range: {directory} has frames 0..{m.n_frames - 1}")
    if not hit.size:
        raise SwarmgenError(f"{directory}: frame {frame} is not rendered yet; rerun `swarmgen render`")
    pos = poses["position"][hit[0]]
    flight = [mean_degree(poses["position"], t) for t in thresholds]
    title = f"{Path(directory).resolve().name}: communication graph, frame {frame} ({len(pos)} drones)"
    fig = graph_figure(pos, thresholds, title, flight)
    return save_figure(fig, out or default_path(directory, "graph", frame))
