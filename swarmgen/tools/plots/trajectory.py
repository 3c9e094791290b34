"""The flight: the formation centre's path coloured by altitude (the figure-8 of the
paper's Fig. 4) and snapshots of the rotating grid with each camera's heading.

A physical flight (``trajectory.dynamics: quadrotor``) adds a row from its stored
records: commanded vs flown path (commanded = the formation-slot reference the SE(3)
controller tracks, :func:`swarmgen.flight.control.slot_reference`: the kinematic path and
grid without jitter on the physical clock t / time_scale), the tracking error, the body
attitude (roll, pitch, yaw: intrinsic z-y-x Euler angles of ``world_from_body``, body x
forward, y left, z up) and the wind at the drones."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ...config import DatasetConfig, TrajectoryConfig, from_dict, rng_for
from ...flight import centre_path, grid_angle
from ...flight.control import ground_reference, slot_reference
from ...flight.plan import flight_seed
from ...scene import build_scene
from ...scene.terrain import scene_ground
from ...store import load_manifest
from ..preview import default_path
from ..sheet import save_figure
from ..views import read_poses
from .sensors import read_flight


def snapshot_frames(frame_index: np.ndarray, k: int) -> np.ndarray:
    """Positions (into ``frame_index``) of ``k`` frames evenly spread over the recorded ones."""
    k = max(1, min(k, len(frame_index)))
    return np.unique(np.round(np.linspace(0, len(frame_index) - 1, k)).astype(np.int64))


def body_attitude(T: np.ndarray) -> np.ndarray:
    """(..., 3) degrees (roll, pitch, yaw) of world_from_body (..., 4, 4): intrinsic z-y-x
    Euler angles (yaw about world z up, then pitch about the new y (left, so positive is
    nose down), then roll about body x forward); yaw unwrapped along the first axis."""
    from scipy.spatial.transform import Rotation

    zyx = Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_euler("ZYX").reshape(T.shape[:-2] + (3,))
    zyx[..., 0] = np.unwrap(zyx[..., 0], axis=0)
    return np.rad2deg(zyx[..., ::-1])


def commanded_positions(t: np.ndarray, traj: TrajectoryConfig, seed: int, ground=None) -> np.ndarray:
    """(T, N, 3) metres: the positions the controller was commanded at times ``t`` (T,) s,
    :func:`~swarmgen.flight.control.slot_reference` of the flight seed (drawn from the
    dataset seed's flight stream, as the render does), lifted by ``ground`` (the scene's
    height field) when ``path.altitude_reference`` is terrain."""
    ref = slot_reference(np.asarray(t, np.float64), traj, flight_seed(rng_for(seed, "flight")))
    if getattr(traj.path, "altitude_reference", "datum") == "terrain":
        ref = ground_reference(ref, ground)
    return ref["position"]


def flight_panels(fig, cell, flight: dict, traj: TrajectoryConfig, commanded: np.ndarray) -> None:
    """The physical flight's row (module docstring) in gridspec ``cell``; ``flight`` =
    :func:`~swarmgen.tools.plots.sensors.read_flight` arrays, ``commanded`` (F, N, 3) m
    (:func:`commanded_positions` at its times)."""
    t = flight["time"]
    T = flight["world_from_body"]
    flown = T[..., :3, 3]
    cmd = commanded
    sub = cell.subgridspec(1, 5, wspace=0.35)
    a = fig.add_subplot(sub[0])
    for d in range(flown.shape[1]):
        a.plot(cmd[:, d, 0], cmd[:, d, 1], color="tab:red", linewidth=0.8, linestyle="--",
               label="commanded (slot reference)" if d == 0 else None)
        a.plot(flown[:, d, 0], flown[:, d, 1], color="tab:blue", linewidth=0.8, label="flown" if d == 0 else None)
    a.set_aspect("equal", adjustable="datalim")
    a.set_title("commanded vs flown (top view)", fontsize=8)
    a.set_xlabel("x east (m)", fontsize=7)
    a.set_ylabel("y north (m)", fontsize=7)
    a.legend(fontsize=6)
    err = np.linalg.norm(flown - cmd, axis=-1)
    b = fig.add_subplot(sub[1])
    b.plot(t, err, color="0.5", linewidth=0.5)
    rms = float(np.sqrt(np.mean(err ** 2)))
    b.plot(t, np.sqrt(np.mean(err ** 2, axis=1)), color="black", linewidth=1.2, label=f"RMS over drones ({rms:.2f} m)")
    b.set_title("tracking error |flown - commanded| (m)", fontsize=8)
    b.legend(fontsize=6)
    att = body_attitude(T)
    c = fig.add_subplot(sub[2])
    for j, (name, color) in enumerate((("roll", "tab:blue"), ("pitch", "tab:orange"))):
        c.plot(t, att[..., j], color=color, linewidth=0.6)
        c.plot([], [], color=color, label=name)
    c.set_title("body roll, pitch (deg)", fontsize=8)
    c.legend(fontsize=6)
    y = fig.add_subplot(sub[3])
    y.plot(t, att[..., 2], color="tab:green", linewidth=0.6)
    y.set_title("body yaw (deg, unwrapped)", fontsize=8)
    w = fig.add_subplot(sub[4])
    wind = flight.get("wind")
    if wind is not None:
        for j, (name, color) in enumerate((("east", "tab:blue"), ("north", "tab:orange"), ("up", "tab:green"))):
            w.plot(t, wind[..., j], color=color, linewidth=0.5, alpha=0.6)
            w.plot(t, wind[..., j].mean(1), color=color, linewidth=1.4, label=f"{name} (mean over drones)")
        w.legend(fontsize=6)
    w.set_title("wind at the drones (m/s)", fontsize=8)
    for ax in (b, c, y, w):
        ax.set_xlabel("time (s)", fontsize=7)
    for ax in (a, b, c, y, w):
        ax.tick_params(labelsize=6)


def trajectory_figure(poses: dict, traj: TrajectoryConfig, snapshots: int = 6, title: str = "",
                      flight: dict | None = None, commanded: np.ndarray | None = None):
    """Figure: centre path over the whole flight (colour = altitude, metres) with every
    drone's recorded track, and ``snapshots`` panels of the formation around its centre.

    poses : :func:`~swarmgen.tools.views.read_poses` arrays.  The snapshot panels plot
    each drone's horizontal offset from the centre (metres; axes x east, y north) and
    an arrow along its optical axis projected onto the ground.  ``flight``: the physical
    flight's records (:func:`~swarmgen.tools.plots.sensors.read_flight`) for a third
    row (:func:`flight_panels`, with ``commanded`` (F, N, 3) m at its times); the path is
    then on the physical clock (t = time_scale x the kinematic one).
    """
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    scale = traj.quadrotor.time_scale if traj.dynamics == "quadrotor" else 1.0
    t_all = np.linspace(0.0, traj.duration, 1200)
    c_all = centre_path(t_all, traj.path)
    sel = snapshot_frames(poses["frame_index"], snapshots)
    n_snap = len(sel)
    rows = 2 if flight is None else 3
    fig = Figure(figsize=(max(10.0 if flight is None else 16.0, 2.4 * n_snap), 9.0 if flight is None else 12.5), dpi=100)
    grid = fig.add_gridspec(rows, n_snap, height_ratios=[2.4, 1.0] + ([1.2] if flight is not None else []),
                            hspace=0.35, wspace=0.3)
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
    centres = centre_path(poses["time"][sel] / scale, traj.path)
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
    ax.set_title(title or f"formation centre path over {traj.duration * scale:g} s, {pos.shape[1]} drones")

    rel_all = pos[sel, :, :2] - centres[:, None, :2]
    lim = 1.25 * float(np.abs(rel_all).max()) + 1.0
    angles = np.rad2deg(grid_angle(poses["time"][sel] / scale, traj.formation))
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
    if flight is not None:
        flight_panels(fig, grid[2, :], flight, traj, commanded)
    return fig


def _physical(directory, m, traj: TrajectoryConfig) -> dict:
    """The keyword arguments of :func:`trajectory_figure` for a physical flight."""
    flight = read_flight(directory)
    ground = None
    if getattr(traj.path, "altitude_reference", "datum") == "terrain":  # the scene's height field
        cfg = from_dict(DatasetConfig, m.config, "manifest.json config")
        # the render job's geometry: the scene without its condition (lighting changes no height)
        ground = scene_ground(build_scene(cfg.scene.without_condition(), rng_for(cfg.scene_seed, "scene")))
    return {"flight": flight, "commanded": commanded_positions(flight["time"], traj, m.seed, ground)}


def plot_trajectory(directory: str | os.PathLike, out: str | os.PathLike | None = None,
                    snapshots: int = 6) -> Path:
    """Write the trajectory figure of dataset ``directory``; returns the PNG path."""
    m = load_manifest(directory)
    traj = from_dict(TrajectoryConfig, m.config["trajectory"], "manifest.json config.trajectory")
    physical = traj.dynamics == "quadrotor"
    seconds = traj.duration * (traj.quadrotor.time_scale if physical else 1.0)
    fig = trajectory_figure(read_poses(directory), traj, snapshots,
                            f"{Path(directory).resolve().name}: formation centre path "
                            f"({seconds:g} s, {traj.drones} drones, altitude as colour"
                            f"{', quadrotor flight' if physical else ''})",
                            **_physical(directory, m, traj) if physical else {})
    return save_figure(fig, out or default_path(directory, "trajectory"))
