"""The flight: the formation centre's path coloured by altitude (the figure-8 of the
paper's Fig. 4) and snapshots of the rotating grid with each camera's heading."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ...config import TrajectoryConfig, from_dict
from ...flight import centre_path, grid_angle
from ...store import load_manifest
from ..sheet import save_figure
from ..views import read_poses


def snapshot_frames(frame_index: np.ndarray, k: int) -> np.ndarray:
    """Positions (into ``frame_index``) of ``k`` frames evenly spread over the recorded ones."""
    k = max(1, min(k, len(frame_index)))
    return np.unique(np.round(np.linspace(0, len(frame_index) - 1, k)).astype(np.int64))


def trajectory_figure(poses: dict, traj: TrajectoryConfig, snapshots: int = 6, title: str = ""):
    """Figure: centre path over the whole flight (colour = altitude, metres) with every
    drone's recorded track, and ``snapshots`` panels of the formation around its centre.

    poses : :func:`~swarmgen.tools.views.read_poses` arrays.  The snapshot panels plot
    each drone's horizontal offset from the centre (metres; axes x east, y north) and
    an arrow along its optical axis projected onto the ground.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    t_all = np.linspace(0.0, traj.duration, 1200)
    c_all = centre_path(t_all, traj.path)
    sel = snapshot_frames(poses["frame_index"], snapshots)
    n_snap = len(sel)
    fig = Figure(figsize=(max(10.0, 2.4 * n_snap), 9.0), dpi=100)
    grid = fig.add_gridspec(2, n_snap, height_ratios=[2.4, 1.0], hspace=0.35, wspace=0.3)
    ax = fig.add_subplot(grid[0, :])
    pts = c_all[:, :2].reshape(-1, 1, 2)
    lines = LineCollection(np.concatenate([pts[:-1], pts[1:]], axis=1), cmap="viridis", linewidths=2.5,
                           label="formation centre")
    lines.set_array(0.5 * (c_all[:-1, 2] + c_all[1:, 2]))
    lines.set_gid("centre-path")
    ax.add_collection(lines)
    pos = poses["position"]
    for d in range(pos.shape[1]):
        ax.plot(pos[:, d, 0], pos[:, d, 1], color="0.6", linewidth=0.5, alpha=0.7, zorder=0)
    ax.plot([], [], color="0.6", linewidth=0.5, label="drone tracks (recorded frames)")
    ax.plot(*c_all[0, :2], marker="o", color="black", linestyle="none", label="start (t = 0)")
    centres = centre_path(poses["time"][sel], traj.path)
    for j, (x, y) in enumerate(centres[:, :2]):
        ax.annotate(str(j + 1), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=9, weight="bold")
    ax.plot(centres[:, 0], centres[:, 1], "k^", markersize=6, label="snapshots below")
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.legend(loc="upper right", fontsize=8)
    bar = fig.colorbar(lines, ax=ax, shrink=0.8)
    bar.set_label("centre altitude z (m)")
    ax.set_title(title or f"formation centre path over {traj.duration:g} s, {pos.shape[1]} drones")

    rel_all = pos[sel, :, :2] - centres[:, None, :2]
    lim = 1.25 * float(np.abs(rel_all).max()) + 1.0
    angles = np.rad2deg(grid_angle(poses["time"][sel], traj.formation))
    for j, f in enumerate(sel):
        a = fig.add_subplot(grid[1, j])
        rel = rel_all[j]
        fwd = poses["world_from_camera"][f, :, :2, 2]  # optical axis (camera z) in world x, y
        a.scatter(rel[:, 0], rel[:, 1], s=14, color="tab:blue", zorder=3, gid="drones")
        a.quiver(rel[:, 0], rel[:, 1], fwd[:, 0], fwd[:, 1], angles="xy", scale_units="xy",
                 scale=1.0 / (0.35 * lim), width=0.012, color="tab:red", zorder=2, gid="headings")
        for d, (x, y) in enumerate(rel):
            a.annotate(str(d), (x, y), textcoords="offset points", xytext=(2, 2), fontsize=5)
        a.set_xlim(-lim, lim)
        a.set_ylim(-lim, lim)
        a.set_aspect("equal")
        a.tick_params(labelsize=6)
        a.set_title(f"{j + 1}: frame {int(poses['frame_index'][f])}, t = {poses['time'][f]:.1f} s\n"
                    f"grid {angles[j] % 360:.0f}°", fontsize=7)
        if j == 0:
            a.set_ylabel("north of centre (m)", fontsize=7)
        a.set_xlabel("east of centre (m)", fontsize=7)
    return fig


def plot_trajectory(directory: str | os.PathLike, out: str | os.PathLike | None = None,
                    snapshots: int = 6) -> Path:
    """Write the trajectory figure of dataset ``directory``; returns the PNG path."""
    from ..preview import default_path

    m = load_manifest(directory)
    traj = from_dict(TrajectoryConfig, m.config["trajectory"], "manifest.json config.trajectory")
    fig = trajectory_figure(read_poses(directory), traj, snapshots,
                            f"{Path(directory).resolve().name}: formation centre path "
                            f"({traj.duration:g} s, {traj.drones} drones, altitude as colour)")
    return save_figure(fig, out or default_path(directory, "trajectory"))
